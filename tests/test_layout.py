"""The package's layout, checked: layers that import only downwards, no private names across
modules, modules of readable length, tests and scripts on the public API, every imported
package declared. Reads source files only (no jax).

The layers, bottom to top (`LAYERS`): a module may import from its own layer and the layers
below it, never from a layer above (imports under `if TYPE_CHECKING:` are annotations only and
do not count). Across subpackages it imports through the subpackage's `__init__`
(`from .._statics import solve_statics`), never a private module of another subpackage.
"""

from __future__ import annotations

import ast
import pathlib
import re
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cr_jax"

#: Bottom to top. Top-level modules and subpackages of cr_jax.
LAYERS = (
    "_config",
    "_validation",
    "_status",
    "_batching",
    "_inputs",
    "_model",
    "_statics",
    "_dynamics",
    "_io",
    "_workflows",
    "_sysid",
    "_control",
    "_plots",
    "_paper",
    "cli",
    "model",
)
MAX_LINES = 400
#: Modules allowed past MAX_LINES, with the reason.
LONG_MODULES: dict[str, str] = {}
#: Lines of a function's body (docstring excluded), at most.
MAX_FUNCTION_LINES = 80
#: "module:function" allowed past MAX_FUNCTION_LINES, with the reason (said in its docstring too).
LONG_FUNCTIONS: dict[str, str] = {}
#: Import name -> distribution name in pyproject.toml, for third-party packages.
DISTRIBUTIONS = {"jax": "jax", "equinox": "equinox", "diffrax": "diffrax", "optax": "optax",
                 "numpy": "numpy", "matplotlib": "matplotlib", "lineax": "lineax",
                 "optimistix": "optimistix"}


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


def _unit(path: pathlib.Path) -> str:
    """The layer a module belongs to ('' for cr_jax/__init__.py)."""
    rel = path.relative_to(PACKAGE)
    return "" if rel.parts == ("__init__.py",) else rel.parts[0].removesuffix(".py")


def _type_checking_nodes(tree) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    return skip


def _imports(path: pathlib.Path):
    """(node, absolute target module parts within cr_jax or None, names) of each import."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_nodes(tree)
    package = list(path.relative_to(ROOT).with_suffix("").parts)
    if package[-1] != "__init__":
        package = package[:-1]
    else:
        package = package[:-1]
    for node in ast.walk(tree):
        if id(node) in skip or not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package[: len(package) - node.level + 1]
            target = base + (node.module.split(".") if node.module else [])
        elif node.module and node.module.split(".")[0] == "cr_jax":
            target = node.module.split(".")
        else:
            continue
        yield node, target, [a.name for a in node.names]


def test_no_private_names_across_modules():
    bad = []
    for path in _modules():
        for node, target, names in _imports(path):
            # `from . import _vec3 as v3` names a module of the same subpackage, not a private
            # name of another module.
            folder = ROOT.joinpath(*target)
            private = [n for n in names if n.startswith("_") and not n.startswith("__")
                       and not (folder / f"{n}.py").exists() and not (folder / n).is_dir()]
            if private:
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {private}")
    assert not bad, "private names imported from another module:\n" + "\n".join(bad)


def test_layers_import_downwards_through_package_interfaces():
    bad = []
    for path in _modules():
        unit = _unit(path)
        for node, target, names in _imports(path):
            if len(target) < 2:  # `from cr_jax import x`: only the public __init__ may do that
                if unit:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports the public "
                               "cr_jax package from inside")
                continue
            other = target[1]
            if other == unit or not unit:
                continue
            if other not in LAYERS or unit not in LAYERS:
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: unknown layer {other!r}")
                continue
            if LAYERS.index(other) > LAYERS.index(unit):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: layer {unit} imports the "
                           f"higher layer {other}")
            if len(target) > 2 and (PACKAGE / other).is_dir():
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: reaches into "
                           f"{'.'.join(target)}; import from cr_jax.{other} instead")
    assert not bad, "\n".join(bad)


def test_modules_have_readable_length():
    long = {str(p.relative_to(PACKAGE)): n for p in _modules()
            if (n := p.read_text().count("\n")) > MAX_LINES}
    unexplained = {k: v for k, v in long.items() if k not in LONG_MODULES}
    assert not unexplained, f"modules over {MAX_LINES} lines: {unexplained}"


def test_functions_have_readable_length():
    long = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            doc = ast.get_docstring(node) or ""
            body = node.body[1:] if doc else node.body
            if not body:
                continue
            lines = body[-1].end_lineno - body[0].lineno + 1
            key = f"{path.relative_to(PACKAGE)}:{node.name}"
            if lines > MAX_FUNCTION_LINES and key not in LONG_FUNCTIONS:
                long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines without a reason:\n" + \
        "\n".join(long)


def test_tests_and_scripts_use_public_names():
    pattern = re.compile(
        r"(from\s+cr_jax\.(?!cli\b|model\b)\w+|import\s+cr_jax\.\w+|cr_jax\._\w+"
        r"|\bcr\._\w+|from\s+cr_jax(\.cli)?\s+import\s+(\w+\s*,\s*)*_)"
    )
    bad = []
    for folder in ("tests", "scripts", "examples"):
        for path in sorted((ROOT / folder).glob("*.py")):
            for k, line in enumerate(path.read_text().splitlines(), 1):
                code = line.split("#")[0]
                if pattern.search(code) and not code.lstrip().startswith(('"', "'", "`")):
                    bad.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
    assert not bad, "non-public cr_jax names:\n" + "\n".join(bad)


def test_every_imported_package_is_declared():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {re.split(r"[<>=!~\[; ]", d)[0].lower() for d in meta["dependencies"]}
    for extra in meta.get("optional-dependencies", {}).values():
        declared |= {re.split(r"[<>=!~\[; ]", d)[0].lower() for d in extra}
    imported = set()
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                imported.add(node.module.split(".")[0])
    third_party = {m for m in imported if m in DISTRIBUTIONS or m not in _stdlib()}
    third_party.discard("cr_jax")
    unknown = sorted(m for m in third_party if m not in DISTRIBUTIONS)
    assert not unknown, f"imports without a known distribution: {unknown}"
    missing = sorted(DISTRIBUTIONS[m] for m in third_party if DISTRIBUTIONS[m] not in declared)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def _stdlib() -> set[str]:
    import sys

    return set(sys.stdlib_module_names) | {"__future__"}


# -- the public API: one entry point per job, few parameters, no loose keywords -----------------
#: The most parameters a public function may take (options beyond them go in an options object).
MAX_PUBLIC_PARAMETERS = 10
#: Public functions allowed a `**` parameter, with the reason.
KEYWORD_FACTORIES = {
    "paper_robot": "the paper's robot with some of `Robot`'s fields replaced: its keywords are "
                   "the fields of `Robot`, checked there",
}
#: The tokens that name an input kind in a function or result name.
KIND_TOKENS = ("displacement", "tension")


def _exported_names() -> set[str]:
    """The names `cr_jax/__init__.py` and `cr_jax/model.py` re-export (`import x as x`)."""
    names = set()
    for path in (PACKAGE / "__init__.py", PACKAGE / "model.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names |= {a.asname or a.name for a in node.names}
    return names


def _public_functions():
    """(name, path, node) of every module-level function of cr_jax that is exported."""
    exported = _exported_names()
    for path in _modules():
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name in exported:
                yield node.name, path, node


def _parameter_count(node: ast.FunctionDef) -> int:
    a = node.args
    return (len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None)
            + (a.kwarg is not None))


def test_public_functions_take_few_parameters_and_no_loose_keywords():
    bad = []
    for name, path, node in _public_functions():
        if _parameter_count(node) > MAX_PUBLIC_PARAMETERS:
            bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {name} takes "
                       f"{_parameter_count(node)} parameters (> {MAX_PUBLIC_PARAMETERS}: use an "
                       "options object)")
        if node.args.kwarg is not None and name not in KEYWORD_FACTORIES:
            bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {name} takes "
                       f"**{node.args.kwarg.arg} (name its parameters)")
    assert not bad, "\n".join(bad)


def test_no_public_name_twice_for_the_two_input_kinds():
    """One entry point per job for either input kind (`Tensions`, `Displacements`): no public
    function `x_displacement` beside `x`, and no result type per kind. The inputs themselves
    (`Tensions`, `Displacements`, the profile classes) are named by their kind."""
    exported = _exported_names()
    twins = []
    for name in sorted(exported):
        lower = name.lower()
        for token in KIND_TOKENS:
            for form in (f"_{token}", f"{token}_"):
                stripped = lower.replace(form, "")
                if stripped != lower and stripped in {n.lower() for n in exported}:
                    twins.append(f"{name} beside {stripped}")
        if name[0].isupper() and name.startswith(("Displacement", "Tension")) and name.endswith(
                ("Solution", "Result", "Jacobian", "Statics")):
            twins.append(f"{name}: a result type of one input kind")
    assert not twins, "public names per input kind:\n" + "\n".join(twins)
