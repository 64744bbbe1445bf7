"""The layering of the package, read from its source:

- no import circles among its modules (each module's imports, at the top or inside a function; those under
  ``if TYPE_CHECKING:`` are for annotations only and never run): any strongly connected set of more than one
  module fails, listing its modules;
- no module reads another object's private attributes;
- no compiled function takes more than 8 parameters (the rest travel in the named records of kernels/records.py).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts and parts[0] in ("dpefe", "dpefe_cli", "dpefe_worker"):
            found[".".join(parts)] = path
    return found


def _type_checking_only(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
    )


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules ``name`` imports when it runs."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: set[str] = set()

    def visit(node: ast.AST) -> None:
        if _type_checking_only(node):
            for child in getattr(node, "orelse", []):
                visit(child)
            return
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            targets.add(origin)
            targets.update(f"{origin}.{alias.name}" for alias in node.names)  # a submodule imported by name
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text()))
    return {t for t in targets if t in modules and t != name}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def test_the_circle_finder_finds_a_circle_and_nothing_else():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_the_import_reader_sees_relative_function_level_and_type_checking_imports_as_they_run(tmp_path):
    source = (
        "from typing import TYPE_CHECKING\nfrom . import b\nif TYPE_CHECKING:\n    from .c import X\n"
        "def f():\n    from .d import y\n"
    )
    (tmp_path / "a.py").write_text(source)
    modules = {m: tmp_path / f"{m}.py" for m in ("p.a", "p.b", "p.c", "p.d")}
    assert _imports("p.a", tmp_path / "a.py", modules) == {"p.b", "p.d"}


def test_no_module_of_the_package_imports_itself_through_others():
    modules = _modules()
    assert len(modules) > 50 and "dpefe._src.envs.grid" in modules
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    circles = _circles(graph)
    assert circles == [], "import circles: " + "; ".join(" -> ".join(c) for c in circles)


#: Underscored names that are public by their owners' contract: a NamedTuple's own API, and os._exit.
PUBLIC_BY_CONTRACT = {"_fields", "_field_defaults", "_replace", "_asdict", "_make", "_exit"}
#: Private reads of another library's objects, each explained where it is made (cpython#83279).
DOCUMENTED = {("dpefe/_src/experiments/backends.py", "process._threads_wakeups")}


def private_reads(root: Path = SRC) -> list[str]:
    """Every ``obj._name`` in the package where ``obj`` is not ``self`` or ``cls`` (and the name not a dunder)."""
    found = []
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Attribute) or not node.attr.startswith("_") or node.attr.startswith("__"):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            read = f"{ast.unparse(node.value)}.{node.attr}"
            if node.attr in PUBLIC_BY_CONTRACT or (relative, read) in DOCUMENTED:
                continue
            found.append(f"{relative}:{node.lineno} {read}")
    return found


def test_the_private_read_finder_sees_reads_of_other_objects_only(tmp_path):
    (tmp_path / "m.py").write_text("def f(a):\n    self._x = a._y\n    return cls._z, a.__len__, b._fields\n")
    assert private_reads(tmp_path) == ["m.py:2 a._y"]


def test_no_module_reads_another_objects_private_attributes():
    offenders = private_reads()
    assert offenders == [], "private reads of other objects: " + "; ".join(offenders)


#: The most parameters a compiled function takes: more are grouped in the named records of kernels/records.py.
MOST_PARAMETERS = 8


def compiled_signatures(root: Path = SRC) -> list[tuple[int, str]]:
    """``(parameters, "file:line name")`` of every function decorated with numba's ``njit`` in the package."""
    found = []
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.FunctionDef):
                continue
            decorators = [d.func if isinstance(d, ast.Call) else d for d in node.decorator_list]
            if any(isinstance(d, ast.Name) and d.id == "njit" for d in decorators):
                count = len(node.args.posonlyargs) + len(node.args.args) + len(node.args.kwonlyargs)
                found.append((count, f"{relative}:{node.lineno} {node.name}"))
    return found


def test_the_signature_reader_counts_the_parameters_of_compiled_functions_only(tmp_path):
    source = "@njit(cache=True)\ndef f(a, b, *, c):\n    pass\n\n@njit\ndef g():\n    pass\n\ndef h(x):\n    pass\n"
    (tmp_path / "k.py").write_text(source)
    assert compiled_signatures(tmp_path) == [(3, "k.py:2 f"), (0, "k.py:6 g")]


def test_no_compiled_function_takes_more_than_eight_parameters():
    found = compiled_signatures()
    assert len(found) > 50  # the kernels were found
    wide = [f"{where} ({count})" for count, where in found if count > MOST_PARAMETERS]
    assert wide == [], "compiled functions with more than 8 parameters: " + "; ".join(wide)
