"""The import graph of ``src/deltafield``, read from the source (pure AST: nothing
is imported): no import cycles between modules, and no production module imports
the tests' NumPy reference ``deltafield.oracle``.

Every ``import`` / ``from ... import`` counts, at module level and inside
functions (a lazy import is still a dependency), ``if TYPE_CHECKING`` ones too;
relative imports are resolved. ``from pkg import name`` is an edge to the
submodule ``pkg.name`` where that is a module, else to ``pkg`` itself (its
``__init__``); the packages Python runs on the way to a module (its parents) are
not edges; an import by name at run time (``importlib.import_module``, the registry's
``"module:Class"`` renderer paths) is not seen. A cycle is a strongly connected
component of more than one module.

``python tests/test_imports.py`` prints the cycles, each with its edges.
"""

from __future__ import annotations

import ast
import sys
from functools import cache
from pathlib import Path


SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "deltafield"
ORACLE = f"{PACKAGE}.oracle"



def module_files(src: Path = SRC) -> dict[str, Path]:
    """{dotted module name: file} of every module of the package (``__init__`` as the package)."""
    out = {}
    for path in sorted((src / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imported(node: ast.AST, module: str, is_package: bool, modules) -> set[str]:
    """The package's modules one import statement names (resolved, submodules as above)."""
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names if alias.name in modules}
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if target not in modules:
        return set()
    submodules = {f"{target}.{alias.name}" for alias in node.names if f"{target}.{alias.name}" in modules}
    if len(submodules) < len(node.names):  # a name the package itself defines (or "*")
        submodules.add(target)
    return submodules


@cache
def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """{module: the package's modules it imports}."""
    files = module_files(src)
    graph = {}
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        is_package = path.name == "__init__.py"
        edges = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                edges |= _imported(node, module, is_package, files)
        edges.discard(module)
        graph[module] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module, each sorted (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        # Iterative depth-first search: (node, iterator over its edges).
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, edges = work[-1]
            advanced = False
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return sorted(out)


def describe(graph: dict[str, set[str]], components: list[list[str]]) -> str:
    """One paragraph a cycle: its modules, then its edges ``a -> b``."""
    lines = []
    for component in components:
        members = set(component)
        lines.append(f"cycle of {len(component)}: {', '.join(component)}")
        lines += [f"    {a} -> {b}" for a in component for b in sorted(graph[a] & members)]
    return "\n".join(lines)


def oracle_importers(graph: dict[str, set[str]]) -> list[str]:
    """``a -> b`` for every module outside the oracle that imports it."""
    inside = lambda m: m == ORACLE or m.startswith(ORACLE + ".")  # noqa: E731
    return [f"{a} -> {b}" for a in sorted(graph) if not inside(a) for b in sorted(graph[a]) if inside(b)]


# -- the checks ------------------------------------------------------------------------------

def test_the_graph_sees_relative_lazy_and_submodule_imports(tmp_path):
    pkg = tmp_path / PACKAGE
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .leaf import X\n")
    (pkg / "sub" / "leaf.py").write_text("X = 1\ndef f():\n    from .. import top\n")
    (pkg / "top.py").write_text("from .sub import leaf\nfrom . import sub\nimport deltafield.other\n")
    (pkg / "other.py").write_text("from deltafield.sub import X\n")
    graph = import_graph.__wrapped__(tmp_path)
    assert graph == {PACKAGE: set(), f"{PACKAGE}.sub": {f"{PACKAGE}.sub.leaf"},
                     f"{PACKAGE}.sub.leaf": {f"{PACKAGE}.top"},
                     f"{PACKAGE}.top": {f"{PACKAGE}.sub.leaf", f"{PACKAGE}.sub", f"{PACKAGE}.other"},
                     f"{PACKAGE}.other": {f"{PACKAGE}.sub"}}
    assert cycles(graph) == [sorted(set(graph) - {PACKAGE})]


def test_no_module_outside_the_oracle_imports_it():
    """The oracle is the tests' reference: production code that used it would check itself."""
    assert oracle_importers(import_graph()) == []


def test_no_import_cycles():
    graph = import_graph()
    found = cycles(graph)
    assert not found, "import cycles:\n" + describe(graph, found)


if __name__ == "__main__":
    graph = import_graph()
    found = cycles(graph)
    print(describe(graph, found) if found else "no import cycles")
    for line in oracle_importers(graph):
        print(f"imports the oracle: {line}")
    sys.exit(1 if found else 0)
