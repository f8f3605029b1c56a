"""JSON records of results: strict JSON (NaN and inf become null), SI units, base frame."""

from __future__ import annotations

import json
import math
from typing import Any

import jax
import numpy as np

#: Units of the fields of `solution_record`.
UNITS = {
    "q": ["1/m", "1/m", "rad"],
    "disk_positions": "m",
    "tip_position": "m",
    "tip_rotation": "1",
    "disk_rotations": "1",
    "segment_tensions": "N",
    "tensions": "N",
    "load_fraction": "1 (of the applied tensions, gravity and load reached by the solve)",
    "residual": "N m (max |Q| per radian of subsegment bend/twist)",
    "frame": "base frame: z0 along the straight robot, gravity along -x0",
}


def to_jsonable(obj: Any) -> Any:
    """Arrays -> nested lists, numpy scalars -> Python; NaN/inf -> None (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (jax.Array, np.ndarray, np.generic)):
        return to_jsonable(np.asarray(obj).tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def solution_record(sol) -> dict[str, Any]:
    """A `StaticsSolution` as a JSON-ready dict (SI units, base frame)."""
    status = int(np.asarray(sol.status))
    return to_jsonable(
        {
            "q": sol.q,
            "disk_positions": sol.disk_positions,
            "disk_rotations": sol.disk_rotations,
            "tip_position": sol.tip_position,
            "tip_rotation": sol.tip_rotation,
            "segment_tensions": sol.segment_tensions,
            "residual": float(np.asarray(sol.residual)),
            "num_steps": int(np.asarray(sol.num_steps)),
            "success": status == 0,
            "status": status,
            "message": sol.message,
            "load_fraction": float(np.asarray(sol.load_fraction)),
        }
    )


def fit_json(result, data_path=None, extra=None) -> str:
    """`FitResult.to_dict()` (plus `data`, `extra`) as strict JSON text (through `to_jsonable`:
    NaN/inf become null)."""
    out = result.to_dict()
    if data_path is not None:
        out["data"] = str(data_path)
    if extra:
        out.update(extra)
    return json.dumps(to_jsonable(out), indent=2, allow_nan=False)
