"""The notebooks in notebooks/ run top to bottom, and their stored outputs are well-formed and
current.

The notebooks are committed executed (so a reader on the web sees the figures);
`python scripts/run_notebooks.py` regenerates the outputs. The tests run each notebook with that
script's executor, without Jupyter: the code cells are exec'd in order in one namespace, with
matplotlib's Agg backend and the notebook's folder as the working directory; the stored outputs
are ignored and the files are not written. The outputs are not compared number by number (the
last digits may differ between machines); instead each code cell carries the SHA-256 of the
source that produced its outputs, and a cell edited since the last run fails the staleness test.

They use the paper robot and the default chunk/block sizes of the workflow functions, so in a
full test run they reuse the compilations of the other workflow tests.
"""

from __future__ import annotations

import base64
import binascii
import json
import pathlib

import helpers
import pytest

import cr_jax

ROOT = pathlib.Path(__file__).parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
# The public names the notebooks use (exported by cr_jax/__init__.py).
PUBLIC = ("hysteresis_loop", "sweep_figure", "tip_bend_angles", "loop_area", "sweep_grid",
          "tension_grid", "tip_jacobian", "tip_jacobians", "manipulability",
          "parameter_jacobian", "read_measurements", "fit_parameters", "fit_figure",
          "inverse_statics")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RERUN = "run `python scripts/run_notebooks.py` to regenerate the stored outputs"


runner = helpers.load_script("run_notebooks")


def read_book(path: pathlib.Path) -> dict:
    book = json.loads(path.read_text(encoding="utf-8"))
    assert book["nbformat"] == 4
    for cell in book["cells"]:
        assert cell["cell_type"] in ("code", "markdown", "raw")
    return book


def _text(value) -> str:
    assert isinstance(value, (str, list)), f"text must be a string or a list of lines: {value!r}"
    if isinstance(value, list):
        assert all(isinstance(line, str) for line in value)
        return "".join(value)
    return value


def check_output(output: dict, where: str) -> None:
    """Assert that `output` is a well-formed nbformat 4 output of a kind the script writes."""
    kind = output.get("output_type")
    assert kind in ("stream", "execute_result", "display_data"), f"{where}: output type {kind!r}"
    if kind == "stream":
        assert output["name"] in ("stdout", "stderr"), where
        _text(output["text"])
        return
    assert isinstance(output["metadata"], dict), where
    data = output["data"]
    assert data and isinstance(data, dict), f"{where}: {kind} without data"
    if kind == "execute_result":
        assert isinstance(output["execution_count"], int), where
    for mime, value in data.items():
        if mime == "image/png":
            assert isinstance(value, str), where
            try:
                png = base64.b64decode(value, validate=False)
            except binascii.Error as err:
                raise AssertionError(f"{where}: image/png is not base64: {err}") from err
            assert png.startswith(PNG_SIGNATURE), f"{where}: image/png is not a PNG"
        else:
            assert mime == "text/plain", f"{where}: unexpected MIME type {mime}"
            _text(value)


def test_notebooks_exist():
    names = [p.name for p in NOTEBOOKS]
    assert names == ["01_sweep_hysteresis.ipynb", "02_tip_jacobian.ipynb",
                     "03_identification.ipynb", "04_inverse_statics.ipynb",
                     "05_mocap_identification.ipynb", "06_real_robot.ipynb",
                     "07_path_following.ipynb"]


def test_public_api_used_by_the_notebooks_is_exported():
    missing = [name for name in PUBLIC if not hasattr(cr_jax, name)]
    assert not missing, f"cr_jax/__init__.py does not export {missing}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_stored_outputs_are_well_formed(path):
    book = read_book(path)
    assert book["metadata"]["language_info"]["name"] == "python"
    count = 0
    for k, cell in enumerate(book["cells"]):
        if cell["cell_type"] != "code":
            continue
        count += 1
        where = f"{path.name}[cell {k}]"
        assert cell["execution_count"] == count, f"{where}: execution_count; {RERUN}"
        for output in cell["outputs"]:
            check_output(output, where)
    # written as the script writes it (sorted keys, indent 1): re-running gives small diffs
    assert path.read_text(encoding="utf-8") == runner.notebook_json(book), \
        f"{path.name} is not in the script's JSON layout; {RERUN}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_stored_outputs_match_the_sources(path):
    stale = []
    for k, cell in enumerate(read_book(path)["cells"]):
        if cell["cell_type"] == "code":
            stored = cell.get("metadata", {}).get(runner.HASH_KEY)
            if stored != runner.source_hash(runner.cell_source(cell)):
                stale.append(k)
    assert not stale, f"{path.name}: cells {stale} (0-based, all cells counted) changed " \
                      f"since their outputs were stored; {RERUN}"


# The real robot's notebook runs a fit: compiled optimised (conftest.py), as test_sysid.py
# compiles the same programs (the same imported robot, rows and solver).
RUNS = [pytest.param(p, marks=pytest.mark.optimised) if p.name == "06_real_robot.ipynb" else p
        for p in NOTEBOOKS]


@pytest.mark.parametrize("path", RUNS, ids=lambda p: p.stem)
def test_notebook_runs(path):
    book = runner.execute_notebook(path)  # ignores the stored outputs; writes nothing
    for k, cell in enumerate(book["cells"]):
        for output in cell.get("outputs", []):
            check_output(output, f"{path.name}[cell {k}] (fresh run)")
