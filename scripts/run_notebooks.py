"""Execute the notebooks in notebooks/ and store their outputs in the .ipynb files (nbformat 4).

No Jupyter needed: each notebook's code cells are exec'd in order in one namespace, with
matplotlib's Agg backend and notebooks/ as the working directory (as tests/test_notebooks.py
runs them). Per code cell the stored outputs are, in this order:

- what the cell printed, as a "stream" output (name "stdout");
- the value of the cell's last statement when it is an expression (as IPython shows it): an
  "execute_result" with its `repr` as "text/plain", or, for a matplotlib Figure, a
  "display_data" with the figure as a base64 PNG;
- every other figure the cell left open in pyplot, as "display_data" (then closed).

Each code cell gets `execution_count` 1..n and `metadata.cr_jax_source_sha256`, the SHA-256 of
its source, so the tests can tell when a cell was edited without re-running this script. The
JSON is written as Jupyter writes it (sorted keys, indent 1, trailing newline); PNGs carry no
software/date metadata, so re-running on the same versions gives the same files.

Usage: python scripts/run_notebooks.py [NOTEBOOK.ipynb ...]   (default: all of notebooks/)
"""

from __future__ import annotations

import ast
import base64
import contextlib
import hashlib
import io
import json
import os
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

NOTEBOOK_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
HASH_KEY = "cr_jax_source_sha256"
DPI = 80  # small PNGs: the four notebooks stay near 0.5 MB together


def cell_source(cell: dict) -> str:
    """The source of a notebook cell as one string (nbformat stores a string or a list of lines)."""
    src = cell["source"]
    return "".join(src) if isinstance(src, list) else src


def source_hash(source: str) -> str:
    """SHA-256 (hex) of a cell's source, stored in the cell metadata under `HASH_KEY`."""
    return hashlib.sha256(source.encode("utf-8")).hexdigest()


def _lines(text: str) -> list[str]:
    return text.splitlines(keepends=True)


def figure_output(fig: Figure) -> dict:
    """A "display_data" output holding `fig` as a base64 PNG (plus its text repr)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    png = base64.b64encode(buffer.getvalue()).decode("ascii")
    return {"data": {"image/png": png + "\n", "text/plain": _lines(repr(fig))},
            "metadata": {}, "output_type": "display_data"}


def run_cell(source: str, namespace: dict, name: str, count: int) -> list[dict]:
    """Exec one cell's `source` in `namespace`; returns its nbformat 4 outputs.

    Exceptions propagate (a notebook that fails is not written).
    """
    tree = ast.parse(source, filename=name)
    last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(tree, name, "exec"), namespace)
        value = None
        if last is not None:
            value = eval(compile(ast.Expression(last.value), name, "eval"), namespace)
    outputs = []
    if printed.getvalue():
        outputs.append({"name": "stdout", "output_type": "stream",
                        "text": _lines(printed.getvalue())})
    if isinstance(value, Figure):
        outputs.append(figure_output(value))
    elif value is not None:
        outputs.append({"data": {"text/plain": _lines(repr(value))}, "execution_count": count,
                        "metadata": {}, "output_type": "execute_result"})
    for number in plt.get_fignums():
        fig = plt.figure(number)
        if fig is not value:
            outputs.append(figure_output(fig))
    plt.close("all")
    return outputs


def execute_notebook(path: pathlib.Path) -> dict:
    """Run the notebook at `path` top to bottom; returns its JSON with fresh outputs.

    Runs in the notebook's folder, ignoring any stored outputs; the file itself is not written.
    """
    book = json.loads(path.read_text(encoding="utf-8"))
    if book.get("nbformat") != 4:
        raise ValueError(f"{path.name}: not an nbformat 4 notebook")
    namespace = {"__name__": "__main__"}
    previous = os.getcwd()
    os.chdir(path.parent)
    try:
        count = 0
        for k, cell in enumerate(book["cells"]):
            if cell["cell_type"] != "code":
                continue
            count += 1
            source = cell_source(cell)
            try:
                cell["outputs"] = run_cell(source, namespace, f"{path.name}[cell {k}]", count)
            except Exception as err:
                raise RuntimeError(f"{path.name}: cell {k} failed: {err!r}") from err
            cell["execution_count"] = count
            cell.setdefault("metadata", {})[HASH_KEY] = source_hash(source)
    finally:
        plt.close("all")
        os.chdir(previous)
    book.setdefault("metadata", {}).setdefault("language_info", {}).setdefault("name", "python")
    return book


def notebook_json(book: dict) -> str:
    """The notebook as Jupyter writes it: sorted keys, indent 1, a trailing newline."""
    return json.dumps(book, indent=1, sort_keys=True, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    paths = [pathlib.Path(a) for a in (argv or [])] or sorted(NOTEBOOK_DIR.glob("*.ipynb"))
    total = 0
    for path in paths:
        text = notebook_json(execute_notebook(path.resolve()))
        path.write_text(text, encoding="utf-8")
        total += len(text.encode("utf-8"))
        print(f"{path.name}: {len(text.encode('utf-8')) / 1024:.0f} KiB")
    print(f"total: {total / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
