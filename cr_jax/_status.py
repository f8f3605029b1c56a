"""The one status vocabulary of cr_jax: `RESULTS`, an `eqx.Enumeration` (as `optimistix.RESULTS`
and `diffrax.RESULTS`) shared by the statics, the dynamics, the fits and the inverse statics.

Every result type carries `status`, the integer code of a `RESULTS` item (its position in the
enumeration: 0 is success), as an array, so that it batches under `vmap`, travels through
`lax` loops and writes to CSV and JSON; `result` gives the item itself and `message` its text;
`success` is `status == 0`. A new cause of failure is one new member here, at the end (the
codes of the others do not change).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np


class RESULTS(eqx.Enumeration):
    """The outcome of a solve, an integration, a fit or an inverse-statics solve."""

    successful = "successful"
    max_steps_reached = "step limit reached without meeting the tolerance"
    non_finite = ("non-finite residual (the robot folded onto itself or the input is "
                  "non-physical)")
    invalid_input = "invalid input (non-finite or negative inputs): not solved"
    line_search_failed = "line search failed repeatedly (restart limit)"
    continuation_failed = ("no equilibrium connected to the straight robot: the load "
                           "continuation stopped short of the full load (a fold of the load "
                           "path)")
    implausible_shape = ("no plausible equilibrium: the shape, or the loading path from "
                         "straight to it, has neighbouring disks colliding or the backbone "
                         "passing through itself")
    integration_failed = "the integration failed"
    bound_reached = ("a fitted unknown stopped at a bound of the fit: the data do not "
                     "determine it")
    statics_failed = "a statics solve at the result did not converge"
    target_out_of_reach = "the target is out of reach: the closest pose found is returned"


#: The members in order: `NAMES[code]` is the member of the integer code `code`.
NAMES = ("successful", "max_steps_reached", "non_finite", "invalid_input", "line_search_failed",
         "continuation_failed", "implausible_shape", "integration_failed", "bound_reached",
         "statics_failed", "target_out_of_reach")
#: The integer code of each member, by name.
CODES = {name: code for code, name in enumerate(NAMES)}


def status_message(status) -> str:
    """The message of the integer code `status` (of the highest code of a batch)."""
    return RESULTS[getattr(RESULTS, NAMES[int(np.max(np.asarray(status)))])]


def optimiser_status(success: bool) -> int:
    """The code of an optimiser's outcome: successful, or its step limit reached (the only way a
    fit's optimiser stops short)."""
    return CODES["successful" if success else "max_steps_reached"]


class StatusMixin:
    """`success`, `result` of a result type with an integer `status` field (host values)."""

    @property
    def success(self) -> bool:
        """True where the job succeeded (status 0)."""
        return bool(np.asarray(self.status) == 0)

    @property
    def result(self):
        """`status` as a `RESULTS` item."""
        return status_item(self.status)


def status_item(status):
    """The `RESULTS` item of the integer code `status` (a scalar; traceable)."""
    item = RESULTS.successful
    for code, name in enumerate(NAMES[1:], 1):
        item = RESULTS.where(jnp.asarray(status) == code, getattr(RESULTS, name), item)
    return item
