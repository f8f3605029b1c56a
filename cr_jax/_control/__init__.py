"""Control: quasi-static path following with hysteresis compensation, and trajectory
optimisation through the dynamics.

`_kernel` (the compiled row-by-row plan through the history step of the statics) -> `_path`
(`PathOptions`, `PathPlan`, `plan_path`: the options, the result and the entry point, with the
memoryless plan and the replay through `solve_statics_history`); `_optimisers` (projected
Levenberg-Marquardt and Adam on the knots of a tension profile) -> `_trajectory`
(`TrajectoryOptions`, `TrajectoryPlan`, `optimise_trajectory`: trajectory optimisation through
the dynamics).
"""

from ._path import PathOptions as PathOptions
from ._path import PathPlan as PathPlan
from ._path import plan_path as plan_path
from ._trajectory import TRAJECTORY_INTEGRATOR as TRAJECTORY_INTEGRATOR
from ._trajectory import TrajectoryObjective as TrajectoryObjective
from ._trajectory import TrajectoryOptions as TrajectoryOptions
from ._trajectory import TrajectoryPlan as TrajectoryPlan
from ._trajectory import optimise_trajectory as optimise_trajectory
from ._trajectory import trajectory_objective as trajectory_objective
