"""Generic sparse nonlinear programming: the problem protocol and our interior point method.

Nothing here knows about wind parks (the scipy.optimize split: problem objects evaluate
functions and derivatives; the algorithm only sees a generic NLP).
"""

from windcli.optimize.ipm.interface import IPMOptions, IPMResult
from windcli.optimize.ipm.serial import solve_ipm
from windcli.optimize.nlp import NonlinearProgram

__all__ = ["IPMOptions", "IPMResult", "NonlinearProgram", "solve_ipm"]
