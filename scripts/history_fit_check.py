"""Check the hysteresis fit (`fit_parameters(..., options=FitOptions(history=True))`) on a
SYNTHETIC loop.

A 3-disk version of the paper's robot is loaded and unloaded quasi-statically (cable 1,
0 -> 9 -> 0 N in 13 rows) with the "stiction" law's memory (`solve_statics_history`, true
mu = 0.20, presliding length 0.2 mm); all disk positions get 0.02 mm of Gaussian noise. The
fit starts from mu = 0.15, 0.1 mm and differentiates through the history (forward mode
through its scan). Prints the truth against the fitted values and 95 % intervals.

    python scripts/history_fit_check.py      (about 1.5 min on 2 cores, mostly compilation)
"""

from __future__ import annotations

import numpy as np

import cr_jax as cr

TRUE = {"friction_coefficient": 0.20, "presliding_length": 2e-4}
NOMINAL = {"friction_coefficient": 0.15, "presliding_length": 1e-4}


def main() -> None:
    true = cr.paper_robot(n_disks=3, **TRUE)
    nominal = cr.paper_robot(n_disks=3, **NOMINAL)
    tensions = np.zeros((13, 3))
    tensions[:, 0] = [0, 1.5, 3, 4.5, 6, 7.5, 9, 7.5, 6, 4.5, 3, 1.5, 0]
    loop = cr.solve_statics_history(true, tensions, initial_friction="none")
    rng = np.random.default_rng(1)
    noisy = np.asarray(loop.disk_positions) + 2e-5 * rng.standard_normal((13, 3, 3))
    # Row 0's friction label ("none") is the history's initial friction state.
    data = cr.Measurements(tensions, np.zeros(13), noisy, (1, 2, 3),
                           ("SYNTHETIC: solve_statics_history of a loading/unloading loop",))
    fit = cr.fit_parameters(nominal, data, ("mu", "presliding_length"),
                            options=cr.FitOptions(history=True, noise_std=2e-5))
    print(fit.table())
    for k, leaf in enumerate(TRUE):
        inside = fit.ci_low[k] <= TRUE[leaf] <= fit.ci_high[k]
        print(f"{fit.names[k]}: true {TRUE[leaf]:.4g}, fitted {fit.values[k]:.4g} "
              f"[{fit.ci_low[k]:.4g}, {fit.ci_high[k]:.4g}], inside: {inside}")


if __name__ == "__main__":
    main()
