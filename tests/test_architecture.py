"""The package layout's rules, checked on the source (ast): docs/ARCHITECTURE.md.

- ``ancf_core`` is the library: outside ``ancf_core.cli`` (the ``ancf`` entry point) no
  module imports ``helicoseir_study`` or ``fmu``, which build on it.
- Each ``ancf_core`` module belongs to a layer (``LAYERS``) and imports only from the
  layers ``MAY_IMPORT`` names: base, elements, model, solvers, scenes, scene drivers;
  identification and sweep beside them; the CLI layer on top.
- No circular import among ``ancf_core`` modules (lazy imports inside functions count:
  they hide a cycle, they do not remove it).
- No private name (``_x``) is imported from a module of another package (directory).
- No module over 600 lines (STYLE.md section 8) except the ones listed, with the reason.
- No function over 80 lines of code (its docstring not counted: numpydoc Parameters
  sections are documentation a reader skips, not code to hold at once) except the ones
  listed, with the reason.
- The former module names kept for outside imports are re-exports only, and nothing in
  ``ancf_core`` imports them.

Each rule is a set difference, so a failure names the module, the line and the import.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ancf_core", "helicoseir_study", "fmu")
APPLICATIONS = ("helicoseir_study", "fmu")
MAX_LINES = 600
MAX_FUNCTION_LINES = 80

#: ancf_core modules outside ancf_core.cli that still import an application package,
#: with the reason; remove an entry when its module no longer imports upward (the test
#: says so).
UPWARD_ALLOWED: dict[str, str] = {}

#: ancf_core's layers: module or package -> layer (the longest matching name wins).
LAYERS: dict[str, str] = {
    "ancf_core": "base",  # the package itself: __version__
    "ancf_core.atomic": "base",
    "ancf_core.limits": "base",
    "ancf_core.parameters": "base",  # the one parameter schema
    "ancf_core.compile": "base",
    "ancf_core.results": "base",
    "ancf_core.elements": "elements",
    "ancf_core.model": "model",
    "ancf_core.solvers": "solvers",
    "ancf_core.scenes": "scenes",
    "ancf_core.scene_analysis": "scene drivers",
    "ancf_core.scene_simulation": "scene drivers",
    "ancf_core.spin_analysis": "scene drivers",
    "ancf_core.analysis": "scene drivers",  # former name
    "ancf_core.simulation": "scene drivers",  # former name
    "ancf_core.identification": "identification",
    "ancf_core.sweep": "sweep",
    "ancf_core.cli": "cli",
}

#: layer -> the other layers it may import (docs/ARCHITECTURE.md); "cli" may import all.
MAY_IMPORT: dict[str, set[str]] = {
    "base": set(),
    "elements": {"base"},
    "model": {"base", "elements"},
    "solvers": {"base", "model"},
    "scenes": {"base", "elements", "model", "solvers"},
    "scene drivers": {"base", "model", "solvers", "scenes"},
    "identification": {"base", "model"},
    "sweep": {"base"},
    "cli": {
        "base",
        "elements",
        "model",
        "solvers",
        "scenes",
        "scene drivers",
        "identification",
        "sweep",
    },
}

#: Modules over MAX_LINES lines, with the reason they are not split yet.
LONG_MODULES: dict[str, str] = {}

#: Functions over MAX_FUNCTION_LINES lines of code ("path::Class.function"), with the
#: reason they are not split yet; remove an entry when its function is split (the test
#: says so).
LONG_FUNCTIONS: dict[str, str] = {}

#: Former module names kept as re-exports for code outside this repository.
FORMER_NAMES: dict[str, str] = {
    "ancf_core.analysis": "ancf_core.scene_analysis",
    "ancf_core.simulation": "ancf_core.scene_simulation",
}
#: ancf_core modules still importing a former name (none left; an entry would say why).
FORMER_NAME_USERS_ALLOWED: set[str] = set()


@dataclass(frozen=True)
class Import:
    """One imported module (and name) of a source module."""

    module: str  # the importing module
    target: str  # the module imported (a submodule if ``from pkg import submodule``)
    name: str | None  # the name imported from target, None for ``import target``
    line: int


def module_name(path: Path) -> str:
    """Return the dotted name of a source file under ROOT."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def source_files(package: str) -> dict[str, Path]:
    """Return module name -> file for every .py file of a package."""
    return {module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))}


MODULES: dict[str, Path] = {
    name: path for package in PACKAGES for name, path in source_files(package).items()
}


def is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def package_of(module: str) -> str:
    """Return the package (directory) a module lives in."""
    return module if is_package(module) else module.rpartition(".")[0]


def imports(module: str) -> Iterator[Import]:
    """Yield every import of a module, at module level or inside functions."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(module, alias.name, None, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the importing package
                parts = package_of(module).split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in MODULES:
                    yield Import(module, sub, None, node.lineno)
                else:
                    yield Import(module, base, alias.name, node.lineno)


def dependencies(module: str) -> set[str]:
    """Return the ancf_core modules a module's imports execute.

    ``import a.b.c`` runs a, a.b and a.b.c; the packages that contain the importing
    module are left out (they run before it and import it, by design).
    """
    out = set()
    for imp in imports(module):
        parts = imp.target.split(".")
        for k in range(1, len(parts) + 1):
            ancestor = ".".join(parts[:k])
            own_package = k < len(parts) and (
                module == ancestor or module.startswith(ancestor + ".")
            )
            if ancestor in MODULES and ancestor != module and not own_package:
                out.add(ancestor)
    return out


def is_cli(module: str) -> bool:
    return module == "ancf_core.cli" or module.startswith("ancf_core.cli.")


def upward_imports() -> dict[str, list[str]]:
    """Return ancf_core module -> its imports of helicoseir_study or fmu."""
    found: dict[str, list[str]] = {}
    for module in MODULES:
        if not module.startswith("ancf_core") or is_cli(module):
            continue
        for imp in imports(module):
            if imp.target.split(".")[0] in APPLICATIONS:
                found.setdefault(module, []).append(f"line {imp.line}: {imp.target}")
    return found


def layer_of(module: str) -> str | None:
    """Return the layer of an ancf_core module (longest LAYERS name), None if none.

    ``ancf_core`` itself names only the package's ``__init__``, not its modules.
    """
    if module == "ancf_core":
        return LAYERS[module]
    parts = module.split(".")
    for k in range(len(parts), 1, -1):
        layer = LAYERS.get(".".join(parts[:k]))
        if layer is not None:
            return layer
    return None


def test_every_module_has_a_layer():
    missing = [m for m in MODULES if m.startswith("ancf_core") and layer_of(m) is None]
    assert not missing, f"add these ancf_core modules to LAYERS: {missing}"


def test_layers_import_only_lower_layers():
    bad = []
    for module in MODULES:
        layer = layer_of(module) if module.startswith("ancf_core") else None
        if layer is None:  # applications, or test_every_module_has_a_layer fails
            continue
        for target in sorted(dependencies(module)):
            if not target.startswith("ancf_core"):
                continue  # applications: test_library_does_not_import_applications
            other = layer_of(target)
            if other != layer and other not in MAY_IMPORT[layer]:
                bad.append(f"{module} ({layer}) imports {target} ({other})")
    assert not bad, f"imports against the layering (MAY_IMPORT): {bad}"


def test_library_does_not_import_applications():
    found = upward_imports()
    unexpected = {m: v for m, v in found.items() if m not in UPWARD_ALLOWED}
    assert not unexpected, (
        "ancf_core modules outside ancf_core.cli import helicoseir_study or fmu "
        f"(move the code to the CLI layer or pass it in): {unexpected}"
    )


def test_upward_allow_list_is_current():
    found = upward_imports()
    stale = sorted(m for m in UPWARD_ALLOWED if m not in found)
    assert not stale, f"no longer import upward, remove from UPWARD_ALLOWED: {stale}"


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Return one cycle of a directed graph as a closed path, or None (DFS colours)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_find_cycle_finds_one():
    # The checker itself on a known graph: a -> b -> c -> a, d -> a.
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "d": {"a", "b"}}) is None


def test_no_circular_imports_in_ancf_core():
    graph = {m: dependencies(m) for m in MODULES if m.startswith("ancf_core")}
    cycle = find_cycle(graph)
    assert cycle is None, f"circular import: {' -> '.join(cycle)}"


@pytest.mark.parametrize("package", PACKAGES)
def test_no_private_names_across_packages(package):
    bad = []
    for module in source_files(package):
        for imp in imports(module):
            if imp.target.split(".")[0] not in PACKAGES:
                continue
            if imp.name is None:  # a module: private if its own name is
                home, _, name = imp.target.rpartition(".")
            else:  # a name defined in the module imp.target
                name, home = imp.name, imp.target
            if home in MODULES:
                home = package_of(home) if imp.name is not None else home
            private = name.startswith("_") and not name.startswith("__")
            # within one package (directory) private names are the package's business
            if private and home != package_of(module):
                bad.append(f"{module} line {imp.line}: {imp.target} {name}")
    assert not bad, f"private names imported from another package: {bad}"


def test_no_name_defined_twice_in_one_scope():
    # a second def of the same name silently replaces the first (fmu/cli.py carried two
    # copies of two checks, the first dead); properties' setters are decorated, not
    # re-defined plain functions, so they are left out
    def plain(node):
        defs = ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef
        return isinstance(node, defs) and not any(
            isinstance(d, ast.Attribute) for d in node.decorator_list
        )

    twice = []
    for name, path in MODULES.items():
        scopes = [("", ast.parse(path.read_text(encoding="utf-8")).body)]
        while scopes:
            where, body = scopes.pop()
            seen: set[str] = set()
            for node in body:
                if isinstance(node, ast.ClassDef):
                    scopes.append((f"{where}{node.name}.", node.body))
                if plain(node):
                    if node.name in seen:
                        twice.append(f"{name}:{where}{node.name}")
                    seen.add(node.name)
    assert not twice, f"defined twice (the first is dead): {twice}"


def test_module_length():
    lengths = {
        str(path.relative_to(ROOT)): len(path.read_text(encoding="utf-8").splitlines())
        for path in MODULES.values()
    }
    long = {p: n for p, n in lengths.items() if n > MAX_LINES and p not in LONG_MODULES}
    assert not long, f"modules over {MAX_LINES} lines (split them): {long}"
    stale = {p: lengths.get(p) for p in LONG_MODULES if lengths.get(p, 0) <= MAX_LINES}
    assert not stale, f"now within {MAX_LINES} lines, remove from LONG_MODULES: {stale}"


def functions(tree: ast.Module) -> Iterator[tuple[str, ast.FunctionDef]]:
    """Yield (qualified name, node) of every function of a module, nested ones too."""

    def visit(node: ast.AST, prefix: str) -> Iterator[tuple[str, ast.FunctionDef]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield prefix + child.name, child
                yield from visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                yield from visit(child, f"{prefix}{child.name}.")
            else:
                yield from visit(child, prefix)

    yield from visit(tree, "")


def code_lines(node: ast.FunctionDef) -> int:
    """Return a function's lines from ``def`` to its end, less its docstring."""
    n = node.end_lineno - node.lineno + 1
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        if isinstance(first.value.value, str):
            n -= first.end_lineno - first.lineno + 1
    return n


def function_lengths() -> dict[str, int]:
    """Return "path::qualified name" -> code lines for every function of PACKAGES."""
    out = {}
    for path in MODULES.values():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for name, node in functions(tree):
            out[f"{path.relative_to(ROOT)}::{name}"] = code_lines(node)
    return out


def test_code_lines_counts_a_known_function():
    # the checker itself: 1 def line + 3 docstring lines + 2 body lines -> 3; a method
    # and a nested function get qualified names
    source = 'class A:\n    def f(self):\n        """Doc.\n\n        More."""\n'
    source += "        def g():\n            pass\n"
    found = dict(functions(ast.parse(source)))
    assert sorted(found) == ["A.f", "A.f.g"]
    assert code_lines(found["A.f"]) == 3
    assert code_lines(found["A.f.g"]) == 2


def test_function_length():
    lengths = function_lengths()
    long = {
        k: n
        for k, n in lengths.items()
        if n > MAX_FUNCTION_LINES and k not in LONG_FUNCTIONS
    }
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines (split them): {long}"
    stale = {
        k: lengths.get(k)
        for k in LONG_FUNCTIONS
        if lengths.get(k, 0) <= MAX_FUNCTION_LINES
    }
    assert not stale, (
        f"gone or now within {MAX_FUNCTION_LINES} lines, remove from LONG_FUNCTIONS: "
        f"{stale}"
    )


@pytest.mark.parametrize("former", sorted(FORMER_NAMES))
def test_former_module_names_are_reexports(former):
    tree = ast.parse(MODULES[former].read_text(encoding="utf-8"))
    for node in tree.body:
        is_doc = isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
        is_all = isinstance(node, ast.Assign) and [
            getattr(t, "id", None) for t in node.targets
        ] == ["__all__"]
        reexport = (
            isinstance(node, ast.ImportFrom) and node.module == FORMER_NAMES[former]
        )
        assert is_doc or is_all or reexport, (
            f"{former} line {node.lineno}: a former name holds only re-exports of "
            f"{FORMER_NAMES[former]}"
        )
    users = {
        m: imp.line
        for m in MODULES
        if m.startswith("ancf_core")
        for imp in imports(m)
        if imp.target == former and m != former
    }
    unexpected = {m: n for m, n in users.items() if m not in FORMER_NAME_USERS_ALLOWED}
    assert not unexpected, f"import {FORMER_NAMES[former]}, not {former}: {unexpected}"


def test_former_name_allow_list_is_current():
    users = {
        m
        for m in MODULES
        if m.startswith("ancf_core")
        for imp in imports(m)
        if imp.target in FORMER_NAMES and m not in FORMER_NAMES
    }
    stale = sorted(FORMER_NAME_USERS_ALLOWED - users)
    assert not stale, f"no longer import a former name, remove: {stale}"
