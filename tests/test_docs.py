"""The documentation site builds with `mkdocs build --strict` (any warning fails it): the notebook
pages are generated with their figures (docs/hooks/notebooks.py), the hook renders each kind of
output, and the API page documents every name docs/api.md lists. Needs the docs packages of the
`test` extra (`pip install ".[test]"`), not jax: the API is read from the source statically.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
#: Import name -> distribution of each package the build needs.
BUILD_PACKAGES = {"mkdocs": "mkdocs", "material": "mkdocs-material",
                  "mkdocstrings": "mkdocstrings", "mkdocstrings_handlers": "mkdocstrings-python"}


def _require_build_packages():
    missing = [dist for name, dist in BUILD_PACKAGES.items()
               if importlib.util.find_spec(name) is None]
    if missing:
        pytest.fail(f"the docs build needs {', '.join(missing)} (not installed): "
                    'pip install ".[test]"')


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> pathlib.Path:
    """The site built by `mkdocs build --strict` into a temporary folder."""
    _require_build_packages()
    out = tmp_path_factory.mktemp("site")
    build = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert build.returncode == 0, f"mkdocs build --strict failed:\n{build.stdout}{build.stderr}"
    return out


def _png_outputs(notebook: pathlib.Path) -> int:
    book = json.loads(notebook.read_text(encoding="utf-8"))
    return sum("image/png" in output.get("data", {})
               for cell in book["cells"] for output in cell.get("outputs", []))


def test_notebooks_exist():
    assert NOTEBOOKS, "no notebooks/*.ipynb to publish"


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda path: path.stem)
def test_notebook_page_shows_its_figures(site, notebook):
    page = site / "notebooks" / notebook.stem / "index.html"
    assert page.is_file(), f"no page for {notebook.name}"
    html = page.read_text(encoding="utf-8")
    assert f"notebooks/{notebook.name}" in html and "scripts/run_notebooks.py" in html
    figures = _png_outputs(notebook)
    assert figures and html.count("<img") == figures
    for number in range(1, figures + 1):
        assert (page.parent / f"figure-{number}.png").is_file()
    assert (site / "notebooks" / notebook.name).is_file()  # the notebook, to download


def test_notebooks_are_in_the_nav(site):
    html = (site / "index.html").read_text(encoding="utf-8")
    assert "Notebooks" in html
    for notebook in NOTEBOOKS:
        assert f"notebooks/{notebook.stem}/" in html


def test_api_page_documents_every_listed_name(site):
    names = re.findall(r"^::: (\S+)", (ROOT / "docs" / "api.md").read_text(), flags=re.M)
    html = (site / "api" / "index.html").read_text(encoding="utf-8")
    assert names
    undocumented = [name for name in names if f'id="{name}"' not in html]
    assert not undocumented, f"no API heading for {undocumented}"


def test_hook_renders_errors_results_and_fenced_text():
    _require_build_packages()
    spec = importlib.util.spec_from_file_location("notebooks_hook",
                                                  ROOT / "docs" / "hooks" / "notebooks.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    book = {"cells": [
        {"cell_type": "markdown", "source": ["# Title\n", "Text."]},
        {"cell_type": "code", "source": "1 / 0", "outputs": [
            {"output_type": "stream", "name": "stdout", "text": ["```\n", "inside\n"]},
            {"output_type": "execute_result", "data": {"text/plain": "42"}},
            {"output_type": "error", "ename": "ZeroDivisionError", "evalue": "division by zero",
             "traceback": ["\x1b[0;31mZeroDivisionError\x1b[0m: division by zero"]}]}]}
    markdown, figures = hook.notebook_markdown(book, "demo")
    assert markdown.startswith("# Title\n\n!!! note") and "`notebooks/demo.ipynb`" in markdown
    assert "```python\n1 / 0\n```" in markdown and "````text\n```\ninside\n````" in markdown
    assert "```text\n42\n```" in markdown
    assert "ZeroDivisionError: division by zero" in markdown and "\x1b" not in markdown
    assert figures == []
