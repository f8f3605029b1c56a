"""The notebooks in notebooks/ run top to bottom: each notebook's code cells are read from the
.ipynb JSON (nbformat 4) and exec'd in order in one namespace, with matplotlib's Agg backend
and the notebook's folder as the working directory (no Jupyter needed).

They use the paper robot and the default chunk/block sizes of the workflow functions, so in a
full test run they reuse the compilations of the other workflow tests.
"""

from __future__ import annotations

import json
import pathlib

import matplotlib
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

import cr_jax  # noqa: E402

NOTEBOOKS = sorted((pathlib.Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
# The public names the notebooks use (exported by cr_jax/__init__.py).
PUBLIC = ("hysteresis_loop", "sweep_figure", "tip_bend_angles", "loop_area", "sweep_grid",
          "tension_grid", "tip_jacobian", "tip_jacobians", "manipulability",
          "parameter_jacobian", "read_measurements", "fit_parameters", "fit_figure",
          "inverse_statics")


def code_cells(path: pathlib.Path) -> list[str]:
    book = json.loads(path.read_text())
    assert book["nbformat"] == 4
    cells = []
    for cell in book["cells"]:
        assert cell["cell_type"] in ("code", "markdown", "raw")
        if cell["cell_type"] == "code":
            src = cell["source"]
            cells.append("".join(src) if isinstance(src, list) else src)
            assert cell.get("outputs", []) == []  # shipped without stale outputs
    return cells


def test_notebooks_exist():
    names = [p.name for p in NOTEBOOKS]
    assert names == ["01_sweep_hysteresis.ipynb", "02_tip_jacobian.ipynb",
                     "03_identification.ipynb", "04_inverse_statics.ipynb"]


def test_public_api_used_by_the_notebooks_is_exported():
    missing = [name for name in PUBLIC if not hasattr(cr_jax, name)]
    assert not missing, f"cr_jax/__init__.py does not export {missing}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, monkeypatch):
    monkeypatch.chdir(path.parent)
    namespace = {"__name__": "__main__"}
    try:
        for k, source in enumerate(code_cells(path)):
            try:
                exec(compile(source, f"{path.name}[cell {k}]", "exec"), namespace)
            except Exception as err:  # noqa: BLE001 - report which cell failed
                raise AssertionError(f"{path.name}: code cell {k} failed: {err!r}") from err
    finally:
        plt.close("all")
