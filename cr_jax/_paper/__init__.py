"""The reproduction of the paper's results (`cr-jax paper`): statics (Table II, Figs. 17 and 19)
and dynamics (Figs. 6-11, 13, 14, 19)."""

from ._dynamics import reproduce_dynamics as reproduce_dynamics
from ._statics import PAPER_TABLE2 as PAPER_TABLE2
from ._statics import reproduce_statics as reproduce_statics
from ._statics import table2_errors as table2_errors
