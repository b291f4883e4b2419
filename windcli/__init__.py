"""windcli: supervisory wind farm control studies.

Optimal active/reactive dispatch of a wind park after a system operator's request, after
R. G. de Almeida, E. D. Castronuovo and J. A. Pecas Lopes, "Optimum Generation Control in Wind
Parks When Carrying Out System Operator Requests", IEEE Trans. Power Systems.

Layers (see docs/architecture.md): ``network`` (park data, Y-bus, AC power flow) ->
``dispatch`` (the paper's problem (1)-(9), our interior point method, results) -> ``studies``
(tables) -> ``cli`` (parse, call, render).
"""

__version__ = "0.1.0"
