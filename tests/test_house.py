"""The house rules, checked: the public API is the table of docs/api.md; importing dpefe loads neither gymnasium
nor numba; no function in src/ is over 60 lines unless its docstring says why; no docstring cites a document
outside the repository; every package under src/ is installed."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import dpefe

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "dpefe"


def test_the_api_table_lists_exactly_the_public_names():
    text = (ROOT / "docs" / "api.md").read_text()
    listed = set()
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("| name") and not line.startswith("|---"):
            listed |= set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", line.split("|")[1]))
    listed.add("__version__")
    assert listed == set(dpefe.__all__), (sorted(listed - set(dpefe.__all__)), sorted(set(dpefe.__all__) - listed))
    for name in dpefe.__all__:
        assert getattr(dpefe, name) is not None


def test_importing_dpefe_is_light():
    heavy = ("gymnasium", "numba", "matplotlib", "ray")
    code = f"import sys, dpefe, dpefe._src.cli; print(*[m in sys.modules for m in {heavy!r}])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False"] * len(heavy)
    code = (
        "import sys, dpefe; dpefe.GridWorldEnv; "
        "print('gymnasium' in sys.modules, 'dpefe/Maze11x11-v0' in dpefe.ENV_IDS)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "True"]


def _functions():
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield path, node


def test_no_function_is_over_60_lines_unless_its_docstring_says_why():
    long = [
        f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for path, node in _functions()
        if node.end_lineno - node.lineno + 1 > 60 and "long because" not in (ast.get_docstring(node) or "")
    ]
    assert not long, long


def test_docstrings_cite_nothing_outside_the_repository():
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        assert "SPEC" not in text, path
        assert not re.search(r"\beq:[A-Za-z]", text), f"{path}: cite the printed number (docs/equations.md)"


def test_every_package_under_src_is_installed():
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = set(config["packages"])
    found = {"dpefe." + ".".join(p.parent.relative_to(SRC).parts) for p in SRC.rglob("__init__.py")}
    found = {p.rstrip(".") for p in found}
    assert found | {"dpefe._bench"} == packages
