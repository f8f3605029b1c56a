"""Robot descriptions on disk: JSON or TOML files with the keys of `Robot` (SI units)."""

from __future__ import annotations

import json
import math
import pathlib
import tomllib

from .._model import Robot

#: Largest robot file read, bytes (a description is well under 10 kB; a bigger file is not one).
MAX_ROBOT_FILE_BYTES = 10_000_000


def load_robot(path: str | pathlib.Path) -> Robot:
    """Read a robot from a `.json` or `.toml` file (keys as in `Robot`; SI units)."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"robot file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise ValueError(f"robot file {path}: expected a .json or .toml file")
    kind = suffix[1:].upper()
    if not path.is_file():
        raise ValueError(f"robot file {path} is not a file")
    size = path.stat().st_size
    if size > MAX_ROBOT_FILE_BYTES:  # a robot description is a few hundred bytes
        raise ValueError(f"robot file {path}: {size} bytes, at most {MAX_ROBOT_FILE_BYTES} "
                         "expected for a robot description")
    try:
        text = path.read_text(encoding="utf-8-sig")
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except OSError as err:
        raise ValueError(f"robot file {path}: cannot read it: {err}") from err
    except UnicodeDecodeError as err:
        raise ValueError(f"robot file {path} is not a UTF-8 text file ({err.reason} at byte "
                         f"{err.start})") from err
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"robot file {path} is not valid {kind}: {err}") from err
    except (RecursionError, MemoryError) as err:  # the parsers recurse once per nesting level
        raise ValueError(f"robot file {path} is not a valid robot description: its {kind} is "
                         f"nested too deeply or too large ({type(err).__name__})") from err
    if not isinstance(data, dict):
        raise ValueError(f"robot file {path}: expected a table/object at the top level")
    try:
        return Robot.from_dict(data)
    except (TypeError, OverflowError) as err:  # a table where a number belongs, 10**400
        raise ValueError(f"robot file {path}: a value has the wrong type ({err})") from err


def _toml_value(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def save_robot(robot: Robot, path: str | pathlib.Path) -> None:
    """Write a robot to `.json` or `.toml` (chosen by the file extension). An inextensible
    cable among extensible ones has `tendon_stiffness` `inf` (TOML) or `"inf"` (JSON, which has
    no infinity); a robot whose cables are all inextensible has no `tendon_stiffness` key."""
    path = pathlib.Path(path)
    data = robot.to_dict()
    if path.suffix.lower() == ".toml":
        lines = ["# cr_jax robot description (SI units)"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in data.items()]
        path.write_text("\n".join(lines) + "\n")
    else:
        if "tendon_stiffness" in data:
            data["tendon_stiffness"] = [k if math.isfinite(k) else "inf"
                                        for k in data["tendon_stiffness"]]
        path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
