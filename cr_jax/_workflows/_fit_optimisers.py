"""The optimisers of `fit_parameters`: host loops around the fit's model (`FitModel`), which
gives residuals and the exact Jacobian together."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ._fit_model import FitModel
from ._fit_specs import bounded_step, held_at_bound


def levenberg_marquardt(model: FitModel, u0, max_steps, tol, verbose, resolution=None):
    """Levenberg-Marquardt (Marquardt's diagonal scaling, gain-ratio damping update) from u0.
    A step is cut where it would take an unknown past its bound (`bounded_step`), and unknowns
    held at a bound by the descent are left out of the next steps' systems; a trial
    whose statics solve fails counts as a rejected step. `model(u)` returns `(residuals,
    jacobian, ok, ...)`; the Jacobian may be a callable that computes it, called only for an
    accepted step (where it costs more than the residuals). With a `resolution` κ it also stops
    where the Gauss-Newton step is shorter than κ standard errors of the estimate (its
    length in the metric JᵀJ/σ², σ² = |r|²/(n − P)): on real data the residuals' own noise
    decides, not the statics solver's.

    **Returns:** `(u, cost history (½|r|² m² per accepted step), steps, success, message)`.
    """
    u = np.asarray(u0, dtype=np.float64)
    res, jac, ok, *_ = model(u)
    if not ok.all():
        raise ValueError(f"fit: the statics solve fails at the starting parameters for samples "
                         f"{np.flatnonzero(~ok).tolist()}")
    r, j = res.reshape(-1), _evaluated(jac).reshape(-1, u.size)
    cost = 0.5 * float(r @ r)
    history = [cost]
    lam, nu = 1e-3, 2.0
    message, success, steps = "step limit reached", False, 0
    for steps in range(1, max_steps + 1):
        jtj, g = j.T @ j, j.T @ r
        # Unknowns at a bound that the descent pushes outward are held; the step solves for
        # the others (the reduced system, the whole one when none is held).
        free = ~held_at_bound(model.specs, u, g)
        jtj_f, g_f = jtj[np.ix_(free, free)], g[free]
        if not np.any(g_f):
            message, success = "gradient is zero", True
            break
        # Decrease predicted by the undamped Gauss-Newton model: at the noise floor it falls
        # below what the solver tolerance (~1e-10 relative) can resolve, so stop there.
        predicted_gn = 0.5 * float(g_f @ np.linalg.lstsq(jtj_f, g_f, rcond=None)[0])
        if predicted_gn <= 1e-10 * cost:
            message, success = "converged (predicted decrease below tolerance)", True
            break
        sigma2 = 2.0 * cost / max(r.size - u.size, 1)  # the residuals' variance
        if resolution is not None and 2.0 * predicted_gn <= resolution**2 * sigma2:
            message, success = (f"converged (the next step is below {resolution:g} standard "
                                "errors)"), True
            break
        d = np.maximum(np.diag(jtj_f), 1e-12 * max(np.max(np.diag(jtj_f)), 1e-300))
        accepted = False
        for _ in range(12):
            step = np.zeros_like(u)
            try:
                step[free] = -np.linalg.solve(jtj_f + lam * np.diag(d), g_f)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            step = bounded_step(model.specs, u, step)
            res_t, jac_t, ok_t, *_ = model(u + step)
            r_t = res_t.reshape(-1)
            cost_t = 0.5 * float(r_t @ r_t) if ok_t.all() else math.inf
            predicted = -(g @ step) - 0.5 * step @ jtj @ step
            rho = (cost - cost_t) / predicted if predicted > 0 else -1.0
            if math.isfinite(cost_t) and cost_t < cost:
                accepted = True
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
        if not accepted:
            message, success = "no further decrease of the cost (at a minimum)", True
            break
        decrease = cost - cost_t
        u, r, j, cost = u + step, r_t, _evaluated(jac_t).reshape(-1, u.size), cost_t
        history.append(cost)
        if verbose:
            print(f"  LM step {steps}: cost {cost:.6e} m^2, max |du| {np.max(np.abs(step)):.2e}, "
                  f"damping {lam:.1e}, gain ratio {rho:.3f}")
        if np.max(np.abs(step)) < tol or decrease <= 1e-14 * cost:
            message, success = "converged (step below tolerance)", True
            break
    return u, history, steps, success, message


def _evaluated(jac) -> np.ndarray:
    return np.asarray(jac() if callable(jac) else jac)


def adam(model: FitModel, u0, max_steps, tol, verbose, learning_rate):
    """Adam (optax) on the gradient Jᵀr from the model; the best point seen is returned.
    Updates are cut at the bound of the log-factors (`bounded_step`).

    **Returns:** `(u, cost history per step, steps, success, message)`.
    """
    import optax

    u = np.asarray(u0, dtype=np.float64)
    opt = optax.adam(learning_rate)
    state = opt.init(jnp.asarray(u))
    history = []
    best = (math.inf, u)
    message, success, k = "step limit reached", False, 0
    for k in range(1, max_steps + 1):
        res, jac, ok, *_ = model(u)
        r = res.reshape(-1)
        cost = 0.5 * float(r @ r) if ok.all() else math.inf
        history.append(cost)
        if cost < best[0]:
            best = (cost, u)
        g = jac.reshape(-1, u.size).T @ r
        updates, state = opt.update(jnp.asarray(g), state)
        if np.max(np.abs(np.asarray(updates))) < tol:
            message, success = "converged (update below tolerance)", True
            break
        u = u + bounded_step(model.specs, u, np.asarray(updates))
        if verbose and k % 25 == 0:
            print(f"  adam step {k}: cost {cost:.6e} m^2")
    return best[1], history, k, success, message
