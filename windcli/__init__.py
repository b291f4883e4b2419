"""windcli: supervisory wind farm control studies.

Optimal active/reactive dispatch of a wind park after a system operator's request, after
R. G. de Almeida, E. D. Castronuovo and J. A. Pecas Lopes, "Optimum Generation Control in Wind
Parks When Carrying Out System Operator Requests", IEEE Trans. Power Systems.

Layers, each importing only those before it (docs/architecture.md): ``core`` -> ``turbine`` ->
``network`` -> ``resource`` -> ``optimize`` (``optimize.ipm``: our interior point method) ->
``dispatch`` (the paper's problem (1)-(9), its solvers and variants) -> ``capability`` ->
``dynamics`` / ``sweep`` / ``studies`` -> ``api`` -> ``cli``.
"""

__version__ = "0.1.0"
