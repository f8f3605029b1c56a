"""Identify a robot from an OpenCR recording and predict its held-out rows.

    python scripts/opencr_fit.py --config GEN.json --data DIR --out OUT [--friction history]
        [--stride 8] [--ablations]  (default friction: none, the best measured)

`GEN.json`: an OpenCR-MuJoCo generation config (the start of the fit); `DIR`: an OpenCR session
directory (`*_tendon_pull.csv`, `*_train.csv`, `*_val.csv`, `*_keypoints.csv`, optionally the
sysid pipeline `*_pipeline.json` for the marker offset). Fits on the train rows only (every
`--stride`-th in the optimiser, all of them for the intervals), predicts the val rows with the
friction state carried through the whole session, and writes `OUT/summary.json`
(`train_rmse_mm`, `val_rmse_mm`, `val_rmse_registered_mm`, `fit_wall_s`, `parameters` with 95 %
intervals, per-pattern errors, the strongest correlations, and with `--ablations` the same
numbers for: no friction, friction without history, rigid tendons, the config unfitted) and
`OUT/tip_paths.png` (3-D tip path, model against data, and the error histogram).

RMSE "rmse" is OpenCR-MuJoCo's convention (Euclidean tip error after subtracting the mean offset
between model and data over the file); "registered" uses the camera transform fitted on the
train rows, with no re-alignment.

With the shipped session: `python scripts/opencr_fit.py --config
cr_jax/_data/opencr_ftdcr_v4/ftdcr_v4_sysid.json --data cr_jax/_data/opencr_ftdcr_v4 --out
out/opencr`.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time
import warnings

import numpy as np

import cr_jax as cr


def _model(imported, marker, friction, rigid=False, pretension=None):
    robot = imported.robot
    if rigid:
        import equinox as eqx
        import jax.numpy as jnp
        robot = eqx.tree_at(lambda r: r.tendon_compliance, robot,
                            jnp.zeros_like(robot.tendon_compliance))
    return cr.RecordingModel(robot, imported.cable_segment, imported.segment_disks,
                             imported.pretension if pretension is None else pretension, marker,
                             friction)


def _params(friction, rigid=False):
    params = list(cr.DEFAULT_RECORDING_PARAMETERS)
    if rigid:
        params.remove("tendon_stiffness")
    if friction != "none":
        params += ["friction", "presliding"]
    return params


#: The pre-tension starts of the friction-free fit (N): the config's, and zero. The fit has
#: local minima; on the FTDCR v4 the zero start ends lower (measured 2026-12-25).
PRETENSION_STARTS = ("config", 0.0)


def _fit(model, session, params, stride, verbose, start=None):
    options = cr.FitOptions(tol=1e-4, max_steps=40, verbose=verbose)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return cr.fit_recording(model, session.keypoints, session.train, params,
                                stride=stride, start=start, options=options)


def _case(imported, marker, session, friction, stride, rigid=False, verbose=False,
          start=None):
    """Fit and predict one model. Without `start`, the friction-free model is fitted from each
    of `PRETENSION_STARTS` and the lowest cost kept; a friction model then starts from it
    (from the config's start the friction fit falls into a worse minimum: mu -> 0 at a higher
    cost, measured 2026-12-25)."""
    if start is None:
        fits = [_fit(_model(imported, marker, "none", rigid,
                            None if p == "config" else np.full(imported.robot.n_cables, p)),
                     session,
                     _params("none", rigid), stride, verbose) for p in PRETENSION_STARTS]
        start = min(fits, key=lambda f: f.cost_history[-1])
        if friction == "none":
            fit = start
            return fit, *(cr.prediction_summary(fit, session.keypoints, rows)
                          for rows in (session.train, session.val))
    fit = _fit(_model(imported, marker, friction, rigid, start.model.pretension), session,
               _params(friction, rigid), stride, verbose, start)
    train = cr.prediction_summary(fit, session.keypoints, session.train)
    val = cr.prediction_summary(fit, session.keypoints, session.val)
    return fit, train, val


def _unfitted(imported, marker, session):
    """The config's parameters, nothing fitted (OpenCR's convention removes the mean offset)."""
    model = _model(imported, marker, "none")
    fit = cr.fit_recording(model, session.keypoints, session.train, ["marker"], stride=4,
                           options=cr.FitOptions(max_steps=1))
    fit.unknowns = np.zeros_like(fit.unknowns)
    return (cr.prediction_summary(fit, session.keypoints, session.train),
            cr.prediction_summary(fit, session.keypoints, session.val))


def _numbers(fit, train, val) -> dict:
    return dict(train_rmse_mm=train["rmse_mm"], val_rmse_mm=val["rmse_mm"],
                val_rmse_registered_mm=val["registered_rmse_mm"],
                fit_wall_s=None if fit is None else fit.seconds,
                failed_rows=train["failed_rows"] + val["failed_rows"])


def _figure(path, session, train, val):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for rows, pred, tag in ((session.train, train, "train"), (session.val, val, "val")):
        data = 1e3 * session.keypoints.tip[rows]
        model = 1e3 * (pred["markers"] - np.mean(pred["markers"] - session.keypoints.tip[rows],
                                                   axis=0))
        ax.plot(*data.T, lw=0.6, label=f"mocap ({tag})")
        ax.plot(*model.T, lw=0.6, ls="--", label=f"cr_jax ({tag})")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    for rows, pred, tag in ((session.train, train, "train"), (session.val, val, "val")):
        e = pred["markers"] - session.keypoints.tip[rows]
        e = 1e3 * np.linalg.norm(e - e.mean(axis=0), axis=1)
        ax2.hist(e, bins=40, alpha=0.6, label=f"{tag}: RMSE {pred['rmse_mm']:.2f} mm")
    ax2.set_xlabel("tip error (mm, mean offset removed)")
    ax2.set_ylabel("rows")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--friction", default="none", choices=("history", "memoryless", "none"))
    ap.add_argument("--stride", type=int, default=8)
    ap.add_argument("--ablations", action="store_true")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    try:
        imported = cr.read_opencr_config(args.config)
        session = cr.read_opencr_session(args.data)
        pipelines = sorted(pathlib.Path(args.data).glob("*pipeline*.json"))
        marker = cr.read_opencr_marker(pipelines[0]) if pipelines else 0.0
    except ValueError as err:
        print(f"opencr_fit: {err}", file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cr.enable_compilation_cache()
    start = time.perf_counter()
    free = _case(imported, marker, session, "none", args.stride, verbose=args.verbose)
    fit, train, val = free if args.friction == "none" else _case(
        imported, marker, session, args.friction, args.stride, verbose=args.verbose,
        start=free[0])
    summary = dict(config=str(args.config), data=str(args.data), friction=args.friction,
                   stride=args.stride, **_numbers(fit, train, val),
                   parameters=fit.parameters(), correlations=fit.strongest_correlations(8),
                   sigma_mm=1e3 * fit.sigma, success=fit.success, message=fit.message,
                   num_steps=fit.num_steps, val_patterns=val["patterns"],
                   train_patterns=train["patterns"], dropped=list(imported.dropped),
                   friction_free=_numbers(*free))
    print(f"fit {fit.seconds:.1f} s ({fit.num_steps} LM steps, {fit.message}): train "
          f"{train['rmse_mm']:.2f} mm, val {val['rmse_mm']:.2f} mm (registered "
          f"{val['registered_rmse_mm']:.2f} mm)")
    _figure(out / "tip_paths.png", session, train, val)
    if args.ablations:
        ablations = {}
        for name, friction, rigid in (("no friction", "none", False),
                                      ("friction without history", "memoryless", False),
                                      ("rigid tendons", args.friction, True)):
            if friction == args.friction and not rigid:
                ablations[name] = _numbers(fit, train, val)
                continue
            if friction == "none" and not rigid:
                ablations[name] = _numbers(*free)
                continue
            # A friction model starts from the friction-free fit, as the main case does.
            try:
                f, t, v = _case(imported, marker, session, friction, args.stride, rigid,
                                start=None if rigid else free[0])
            except ValueError as err:  # e.g. rigid tendons: rows over-constrained at the start
                ablations[name] = dict(error=str(err))
                print(f"{name}: not fitted ({err})")
                continue
            ablations[name] = _numbers(f, t, v)
            print(f"{name}: train {t['rmse_mm']:.2f} mm, val {v['rmse_mm']:.2f} mm")
        t, v = _unfitted(imported, marker, session)
        ablations["config unfitted"] = _numbers(None, t, v)
        print(f"config unfitted: train {t['rmse_mm']:.2f} mm, val {v['rmse_mm']:.2f} mm")
        summary["ablations"] = ablations
    summary["script_wall_s"] = time.perf_counter() - start
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=_plain))
    print(f"wrote {out / 'summary.json'} and {out / 'tip_paths.png'}")
    return 0


def _plain(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    raise TypeError(type(x))


if __name__ == "__main__":
    sys.exit(main())
