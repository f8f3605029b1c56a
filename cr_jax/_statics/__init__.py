"""Static equilibria: the globalised quasi-Newton solve and its implicit derivatives."""

from ._solve import STATUS_MESSAGES as STATUS_MESSAGES
from ._solve import NonConvergenceError as NonConvergenceError
from ._solve import StaticsSolution as StaticsSolution
from ._solve import solve_statics as solve_statics
