"""The scripts under `scripts/` (benchmarks, studies, data makers) are not run by the suite: check
that every cr_jax name they use exists, so that an API change that forgets a caller fails here
and not in the next benchmark run. Reads their source (no script is run)."""

from __future__ import annotations

import ast
import pathlib

import pytest

import cr_jax as cr
from cr_jax import cli

SCRIPTS = sorted((pathlib.Path(__file__).resolve().parents[1] / "scripts").glob("*.py"))
MODULES = {"cr_jax": cr, "cr_jax.model": cr.model, "cr_jax.cli": cli}


def _missing(tree: ast.AST) -> set[str]:
    missing = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module in MODULES:
            missing |= {f"{node.module}.{a.name}" for a in node.names
                        if not hasattr(MODULES[node.module], a.name)}
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id == "cr" and not hasattr(cr, node.attr):
            missing.add(f"cr.{node.attr}")
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute) \
                and isinstance(node.value.value, ast.Name) and node.value.value.id == "cr" \
                and node.value.attr in ("model", "paper", "plotting") \
                and not hasattr(getattr(cr, node.value.attr), node.attr):
            missing.add(f"cr.{node.value.attr}.{node.attr}")
    return missing


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_script_uses_existing_names(path):
    assert not _missing(ast.parse(path.read_text())), path.name


def test_the_check_finds_a_missing_name():
    assert _missing(ast.parse("import cr_jax as cr\nfrom cr_jax import friction_sign\n"
                              "cr.solve_statics_displacement\ncr.model.hat")) == {
        "cr_jax.friction_sign", "cr.solve_statics_displacement"}
