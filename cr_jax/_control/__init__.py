"""Control: quasi-static path following with hysteresis compensation.

`_kernel` (the compiled row-by-row plan through the history step of the statics) -> `_path`
(`PathOptions`, `PathPlan`, `plan_path`: the options, the result and the entry point, with the
memoryless plan and the replay through `solve_statics_history`).
"""

from ._path import PathOptions as PathOptions
from ._path import PathPlan as PathPlan
from ._path import plan_path as plan_path
