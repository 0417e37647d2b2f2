"""The layer map of ARCHITECTURE.md, held against the code: which package may import which,
no import cycles, one import name installed, and a light `knotlog` program.

Imports are read from the source (every `import` and `from ... import`, also inside
functions and `TYPE_CHECKING` blocks), so a lazy import breaks a rule as a top-level one
does. Cycles are looked for among the imports that run when a module loads.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from dataclasses import dataclass
from importlib.metadata import distribution
from pathlib import Path

import pytest
from knotlog_runner import REPO

# Each layer (a subpackage of `knotlog`, in the repository folder of the same name) and
# the layers it may import, bottom to top, as ARCHITECTURE.md draws them. The root
# package `knotlog` holds only the version and may be imported by every layer.
LAYERS: dict[str, frozenset[str]] = {
    "core": frozenset(),
    "schemas": frozenset({"core"}),
    "recorder": frozenset({"core", "schemas"}),
    "analysis": frozenset({"core", "schemas"}),
    "guard": frozenset({"core", "schemas", "recorder", "analysis"}),
    "cli": frozenset({"core", "schemas", "recorder", "analysis", "guard"}),
}
FOLDERS = {
    "core": "core",
    "schemas": "schemas",
    "recorder": "recorder",
    "analysis": "analysis",
    "guard": "guard",
}
OLD_TOP_LEVEL = ("recorder", "analysis", "schemas", "core", "guard")


@dataclass(frozen=True)
class Import:
    source: Path  # the importing file
    line: int
    module: str  # the imported module's full name
    at_load: bool  # runs when the importing module loads (not in a function, not typing)


def module_name(path: Path) -> str:
    """The import name of a source file of the `knotlog` package."""
    relative = path.relative_to(REPO)
    parts = list(relative.with_suffix("").parts)
    if parts[0] in FOLDERS:
        parts.insert(0, "knotlog")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str | None:
    """The layer of a `knotlog.*` module: `core`, ..., `cli` for the program on top,
    None for the root package `knotlog` itself and for modules outside knotlog."""
    parts = module.split(".")
    if parts[0] != "knotlog" or len(parts) == 1:
        return None
    return parts[1] if parts[1] in FOLDERS else "cli"


def package_sources() -> list[Path]:
    files = [p for folder in FOLDERS.values() for p in sorted((REPO / folder).rglob("*.py"))]
    files += sorted((REPO / "knotlog").glob("*.py"))
    return [p for p in files if "generated" not in p.relative_to(REPO).parts]


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(path: Path) -> list[Import]:
    """Every import in `path`, with whether it runs when the module loads."""
    found: list[Import] = []

    def deferred(node: ast.AST) -> bool:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            return True
        return isinstance(node, ast.If) and _is_type_checking(node)

    def visit(node: ast.AST, at_load: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                found.extend(Import(path, child.lineno, a.name, at_load) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                assert child.level == 0, f"{path}:{child.lineno}: a relative import"
                base = child.module or ""
                for alias in child.names:  # `from package import module` imports the module
                    candidate = f"{base}.{alias.name}"
                    module = candidate if _source_of(candidate) is not None else base
                    found.append(Import(path, child.lineno, module, at_load))
            else:
                visit(child, at_load and not deferred(child))

    visit(ast.parse(path.read_text(), filename=str(path)), True)
    return found


def _source_of(module: str) -> Path | None:
    """The source file of a `knotlog.*` module, or None if it is not one."""
    parts = module.split(".")
    if parts[0] != "knotlog" or len(parts) == 1:
        return None
    if parts[1] in FOLDERS:
        path = REPO.joinpath(FOLDERS[parts[1]], *parts[2:])
    else:
        path = REPO.joinpath("knotlog", *parts[1:])
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


ALL_IMPORTS = [i for path in package_sources() for i in imports_of(path)]


def test_the_layer_map_covers_every_package_folder() -> None:
    assert set(LAYERS) == {*FOLDERS, "cli"}
    architecture = (REPO / "ARCHITECTURE.md").read_text()
    for layer in FOLDERS:
        assert f"knotlog.{layer}" in architecture, f"ARCHITECTURE.md does not name {layer}"


def test_each_layer_imports_only_the_layers_below_it() -> None:
    broken = []
    for imp in ALL_IMPORTS:
        source_layer, target_layer = layer_of(module_name(imp.source)), layer_of(imp.module)
        if source_layer is None or target_layer is None or source_layer == target_layer:
            continue
        if target_layer not in LAYERS[source_layer]:
            where = f"{imp.source.relative_to(REPO)}:{imp.line}"
            broken.append(f"{where}: {source_layer} imports {imp.module}")
    assert not broken, "\n".join(broken)


def test_the_recorder_and_the_analysis_never_import_each_other() -> None:
    crossing = [
        f"{i.source.relative_to(REPO)}:{i.line} imports {i.module}"
        for i in ALL_IMPORTS
        if {layer_of(module_name(i.source)), layer_of(i.module)} == {"recorder", "analysis"}
    ]
    assert not crossing, "\n".join(crossing)


@pytest.mark.parametrize("folder", ["knotlog", *FOLDERS.values(), "tests", "bench"])
def test_code_imports_the_packages_only_under_the_knotlog_name(folder: str) -> None:
    """`import recorder` would load a second copy of a module beside `knotlog.recorder`."""
    stale = []
    # knotlog/ holds links to the layer folders: those are checked under their own names.
    files = (REPO / folder).glob("*.py") if folder == "knotlog" else (REPO / folder).rglob("*.py")
    for path in sorted(p for p in files if "generated" not in p.parts):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            stale += [
                f"{path.relative_to(REPO)}:{node.lineno}: {name}"
                for name in names
                if name.split(".")[0] in OLD_TOP_LEVEL
            ]
    assert not stale, "\n".join(stale)


def test_no_module_imports_itself_in_a_circle_when_it_loads() -> None:
    graph: dict[str, set[str]] = {}
    for imp in ALL_IMPORTS:
        source = module_name(imp.source)
        graph.setdefault(source, set())
        if imp.at_load and _source_of(imp.module) is not None and imp.module != source:
            graph[source].add(imp.module)
    cycles = [c for c in _strongly_connected(graph) if len(c) > 1]
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(sorted(c)) for c in cycles)


def _strongly_connected(graph: dict[str, set[str]]) -> list[set[str]]:
    """Tarjan's strongly connected components."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[set[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            out.append(component)

    for v in list(graph):
        if v not in index:
            connect(v)
    return out


def test_the_installed_distribution_has_one_top_level_package_knotlog() -> None:
    top_level = distribution("knotlog").read_text("top_level.txt") or ""
    assert top_level.split() == ["knotlog"]


def test_the_knotlog_program_starts_without_loading_the_simulator_or_the_learners() -> None:
    """`knotlog --help` stays fast: pybullet, open3d, scikit-learn, DuckDB and rerun load
    when a command that needs them runs."""
    heavy = ("pybullet", "open3d", "sklearn", "duckdb", "rerun", "scipy", "matplotlib", "ray")
    code = (
        "import sys; from knotlog.cli import build_parser; build_parser(); "
        f"print(' '.join(m for m in {heavy!r} if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    )
    assert done.stdout.strip() == ""
