"""mkdocs hook: the executed notebooks in notebooks/ as pages of the site, without Jupyter.

At build time each `notebooks/NAME.ipynb` (nbformat 4, committed with its outputs by
`scripts/run_notebooks.py`) becomes a generated page `notebooks/NAME.md`, listed in a
"Notebooks" section appended to the nav, with its title taken from the notebook's first heading:

- markdown cells as they are;
- code cells as ```python fences;
- "stream" outputs, and the "text/plain" of results without a figure, as plain fences;
- "image/png" outputs as image files `notebooks/NAME/figure-K.png` beside the page;
- "error" outputs as their traceback (ANSI colours removed), in a plain fence.

Other output types (HTML, JavaScript widgets) are left out. The notebook itself is published
too (`notebooks/NAME.ipynb`), and the page links to it. Nothing is executed here: the pages show
the stored outputs, which tests/test_notebooks.py keeps current.

Registered in mkdocs.yml under `hooks:`; uses the `on_config`, `on_files` and `on_serve`
events and `File.generated` (mkdocs >= 1.6).
"""

from __future__ import annotations

import base64
import json
import pathlib
import re

from mkdocs.structure.files import File

SECTION = "Notebooks"
ANSI_ESCAPE = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def notebook_paths(config) -> list[pathlib.Path]:
    """The notebooks of the repository (notebooks/*.ipynb beside mkdocs.yml), sorted by name."""
    root = pathlib.Path(config.config_file_path).resolve().parent
    return sorted((root / "notebooks").glob("*.ipynb"))


def _text(value: str | list[str]) -> str:
    """nbformat stores text as one string or a list of lines."""
    return "".join(value) if isinstance(value, list) else value


def _fence(body: str, language: str = "text") -> str:
    """`body` in a backtick fence longer than any backtick run inside it."""
    longest = max((len(run) for run in re.findall(r"`+", body)), default=0)
    ticks = "`" * max(3, longest + 1)
    return f"{ticks}{language}\n{body.rstrip()}\n{ticks}"


def _title(book: dict, name: str) -> str:
    """The first level-1 heading of the notebook's markdown, or its file name."""
    for cell in book["cells"]:
        if cell["cell_type"] == "markdown":
            for line in _text(cell["source"]).splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return name


def _render_output(output: dict, name: str, figures: list[bytes]) -> str:
    """One output as Markdown; a PNG is appended to `figures` and linked by its file name."""
    kind = output["output_type"]
    if kind == "stream":
        return _fence(_text(output["text"]))
    if kind == "error":
        traceback = "\n".join(output.get("traceback") or [])
        return _fence(ANSI_ESCAPE.sub("", traceback) or f"{output['ename']}: {output['evalue']}")
    data = output.get("data", {})
    if "image/png" in data:
        figures.append(base64.b64decode(_text(data["image/png"])))
        return f"![Figure {len(figures)} of {name}]({name}/figure-{len(figures)}.png)"
    if "text/plain" in data:
        return _fence(_text(data["text/plain"]))
    return ""


def notebook_markdown(book: dict, name: str) -> tuple[str, list[bytes]]:
    """The Markdown page of the notebook `name` (its JSON `book`) and the PNGs it links to."""
    note = (f'!!! note "Executed notebook"\n    This page is the executed notebook '
            f"[`notebooks/{name}.ipynb`]({name}.ipynb), shown with its stored outputs. After "
            "editing it, regenerate the outputs with `python scripts/run_notebooks.py`.")
    blocks, figures = [], []
    for cell in book["cells"]:
        source = _text(cell["source"])
        if cell["cell_type"] == "markdown":
            blocks.append(source)
        elif cell["cell_type"] == "code":
            if source.strip():
                blocks.append(_fence(source, "python"))
            blocks += [_render_output(output, name, figures) for output in cell["outputs"]]
    title = _title(book, name)
    if blocks and blocks[0].startswith(f"# {title}"):  # the note goes just under the title
        heading, _, rest = blocks[0].partition("\n")
        blocks[:1] = [heading, note, rest.lstrip("\n")]
    else:
        blocks.insert(0, note)
    return "\n\n".join(block for block in blocks if block.strip()) + "\n", figures


def on_config(config):
    """Append the "Notebooks" section, one page per notebook, to an explicit nav."""
    if config.nav is not None:
        pages = []
        for path in notebook_paths(config):
            book = json.loads(path.read_text(encoding="utf-8"))
            pages.append({_title(book, path.stem): f"notebooks/{path.stem}.md"})
        config.nav.append({SECTION: pages})
    return config


def on_files(files, *, config):
    """Add each notebook's generated page, its figures and the notebook itself to the site."""
    for path in notebook_paths(config):
        book = json.loads(path.read_text(encoding="utf-8"))
        if book.get("nbformat") != 4:
            raise ValueError(f"{path.name}: not an nbformat 4 notebook")
        markdown, figures = notebook_markdown(book, path.stem)
        files.append(File.generated(config, f"notebooks/{path.stem}.md", content=markdown))
        files.append(File.generated(config, f"notebooks/{path.name}", abs_src_path=str(path)))
        for number, png in enumerate(figures, 1):
            uri = f"notebooks/{path.stem}/figure-{number}.png"
            files.append(File.generated(config, uri, content=png))
    return files


def on_serve(server, *, config, builder):
    """`mkdocs serve` rebuilds when a notebook changes."""
    for path in notebook_paths(config):
        server.watch(str(path))
    return server
