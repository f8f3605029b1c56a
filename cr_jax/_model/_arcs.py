"""Entire functions of θ² that the constant-curvature arc needs, with their derivatives.

For θ² = L0² (β² + γ²) the arc kinematics use s = sin θ/θ, a = (1 − cos θ)/θ²,
b = (θ − sin θ)/θ³ and their derivatives with respect to θ². Each is evaluated by its power
series below `SERIES_SWITCH_THETA2` and by its closed form above, with the "double where"
(each branch only ever sees arguments where it is accurate and finite), so values and all
derivatives are finite at θ = 0, the straight robot.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# Below this θ² (θ < 1 rad) the power series are used (10 terms: truncation < 1e-19); above it the
# closed forms, whose cancellation there costs less than a factor 10. A switch at small θ² (1e-2)
# cost 1e-10 relative in the derivatives of b = (1 - s)/θ².
SERIES_SWITCH_THETA2 = 1.0
SERIES_TERMS = 10


def power_series(x: jax.Array, coefficients: list[float]) -> jax.Array:
    """Σ_k c_k x^k by Horner's rule."""
    out = jnp.zeros_like(x) + coefficients[-1]
    for c in coefficients[-2::-1]:
        out = out * x + c
    return out


_FACT = [float(math.factorial(k)) for k in range(2 * SERIES_TERMS + 6)]
_S_COEF = [(-1) ** k / _FACT[2 * k + 1] for k in range(SERIES_TERMS)]
_A_COEF = [(-1) ** k / _FACT[2 * k + 2] for k in range(SERIES_TERMS)]
_B_COEF = [(-1) ** k / _FACT[2 * k + 3] for k in range(SERIES_TERMS)]
_DA_COEF = [(-1) ** (k + 1) * (k + 1) / _FACT[2 * k + 4] for k in range(SERIES_TERMS)]


def arc_coefficients(theta2: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Entire functions of θ² >= 0 used by the arc kinematics.

    **Returns:** s = sin θ/θ, a = (1 - cos θ)/θ², b = (θ - sin θ)/θ³ and a' = da/d(θ²).
    (ds/d(θ²) = (b - a)/2.) Uses the "double where": the closed forms never see θ² < 1 and the
    series never see large θ², so every derivative stays finite, including at θ = 0.
    """
    small = theta2 < SERIES_SWITCH_THETA2
    t2 = jnp.where(small, 1.0, theta2)
    th = jnp.sqrt(t2)
    sin_th = jnp.sin(th)
    half = jnp.sin(0.5 * th)
    s_big = sin_th / th
    a_big = 2.0 * half * half / t2  # 1 - cos θ = 2 sin²(θ/2), no cancellation
    b_big = (1.0 - s_big) / t2
    da_big = (s_big - 2.0 * a_big) / (2.0 * t2)
    x = jnp.where(small, theta2, 0.0)
    return (
        jnp.where(small, power_series(x, _S_COEF), s_big),
        jnp.where(small, power_series(x, _A_COEF), a_big),
        jnp.where(small, power_series(x, _B_COEF), b_big),
        jnp.where(small, power_series(x, _DA_COEF), da_big),
    )


# Series of b' = db/dθ² and a'' = d²a/d(θ²)² (see `arc_coefficients`), same switch and length.
_DB_COEF = [(-1) ** (k + 1) * (k + 1) / math.factorial(2 * k + 5) for k in range(SERIES_TERMS)]
_DDA_COEF = [(-1) ** (k + 2) * (k + 2) * (k + 1) / math.factorial(2 * k + 6)
             for k in range(SERIES_TERMS)]


def arc_second_derivatives(theta2: jax.Array, coefficients=None) -> tuple[jax.Array, jax.Array]:
    """b' = db/dθ² = (a − 3b)/(2θ²) and a'' = d²a/d(θ²)² = (s' − 4a')/(2θ²) with s' = (b − a)/2,
    entire in θ² (series below `SERIES_SWITCH_THETA2`, closed forms above, "double where" as in
    `arc_coefficients`). `coefficients`: `arc_coefficients(theta2)` if the caller has them."""
    small = theta2 < SERIES_SWITCH_THETA2
    s, a, b, da = arc_coefficients(theta2) if coefficients is None else coefficients
    t2 = jnp.where(small, 1.0, theta2)
    db_big = (a - 3.0 * b) / (2.0 * t2)
    dda_big = (0.5 * (b - a) - 4.0 * da) / (2.0 * t2)
    x = jnp.where(small, theta2, 0.0)
    return (jnp.where(small, power_series(x, _DB_COEF), db_big),
            jnp.where(small, power_series(x, _DDA_COEF), dda_big))
