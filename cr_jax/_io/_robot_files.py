"""Robot descriptions on disk: JSON or TOML files with the keys of `Robot` (SI units)."""

from __future__ import annotations

import json
import pathlib
import tomllib

from .._model import Robot


def load_robot(path: str | pathlib.Path) -> Robot:
    """Read a robot from a `.json` or `.toml` file (keys as in `Robot`; SI units)."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"robot file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise ValueError(f"robot file {path}: expected a .json or .toml file")
    text = path.read_text()
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"robot file {path} is not valid {suffix[1:].upper()}: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"robot file {path}: expected a table/object at the top level")
    try:
        return Robot.from_dict(data)
    except TypeError as err:  # e.g. a table where a number belongs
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
    """Write a robot to `.json` or `.toml` (chosen by the file extension)."""
    path = pathlib.Path(path)
    data = robot.to_dict()
    if path.suffix.lower() == ".toml":
        lines = ["# cr_jax robot description (SI units)"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in data.items()]
        path.write_text("\n".join(lines) + "\n")
    else:
        path.write_text(json.dumps(data, indent=2) + "\n")
