"""The package's imports run one way (scene -> model -> forces / solvers -> simulation -> record / bench -> cli).

The graph is read from the source with ``ast``: every ``import`` and ``from ... import`` of a
module of the package, at module level or inside a function (a lazy import is how a cycle hides:
it runs only when the function is called, so importing the package never shows it). A module
imported by a name computed at run time (``importlib.import_module``) is not seen.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

# An import edge (importer, imported) that may close a cycle, with the reason it cannot be avoided.
# Keep this empty: move what both sides need into the lower module instead.
EXEMPT: dict[tuple[str, str], str] = {}


def module_files(package: Path) -> dict[str, Path]:
    """Every module of ``package`` by its dotted name (a package by its own name, not ``__init__``)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def import_graph(package: Path) -> dict[str, dict[str, str]]:
    """importer -> {imported module: "file:line" of the import}, for the package's own modules only.

    ``from X import n`` is an edge to the module ``X.n`` where that is a module, else to ``X``.
    """
    modules = module_files(package)
    graph: dict[str, dict[str, str]] = {name: {} for name in modules}
    for name, path in modules.items():
        here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = here[:len(here) - node.level + 1] if node.level else []
                mod = ".".join(base + ([node.module] if node.module else []))
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod for a in node.names]
            else:
                continue
            for target in targets:
                if target in modules and target != name:
                    graph[name].setdefault(target, f"{path.relative_to(package.parent)}:{node.lineno}")
    return graph


def find_cycle(graph: dict[str, dict[str, str]]) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None: a depth-first search that stops at the first back edge."""
    state: dict[str, str] = {}  # "open" while on the current path, "done" after
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = "done"
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start)):
            return found
    return None


def describe(graph: dict[str, dict[str, str]], cycle: list[str]) -> str:
    return "import cycle: " + " -> ".join(cycle) + " (" + ", ".join(
        f"{a} imports {b} at {graph[a][b]}" for a, b in zip(cycle, cycle[1:])) + ")"


def test_the_package_has_no_import_cycle():
    graph = import_graph(REPO / "wetcloth")
    for importer, imported in EXEMPT:
        graph[importer].pop(imported, None)
    cycle = find_cycle(graph)
    assert cycle is None, describe(graph, cycle)


def test_every_exemption_is_an_import_the_package_has_with_its_reason():
    graph = import_graph(REPO / "wetcloth")
    for (importer, imported), reason in EXEMPT.items():
        assert imported in graph.get(importer, {}), f"{importer} no longer imports {imported}: drop the exemption"
        assert reason.strip(), f"{importer} -> {imported}: say why the import cannot go"


def test_a_lazy_import_that_closes_a_cycle_is_found(tmp_path):
    """A cycle through an import inside a function, and through ``from . import name``, is named with its lines."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "low.py").write_text("import math\n\n\ndef f():\n    from .sub.high import g\n    return g\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "high.py").write_text("from .. import low\n")
    (pkg / "top.py").write_text("from pkg.sub import high\nfrom .low import f\n")
    graph = import_graph(pkg)
    assert graph["pkg.top"] == {"pkg.sub.high": "pkg/top.py:1", "pkg.low": "pkg/top.py:2"}
    cycle = find_cycle(graph)
    assert cycle == ["pkg.low", "pkg.sub.high", "pkg.low"]
    assert "pkg.low imports pkg.sub.high at pkg/low.py:5" in describe(graph, cycle)
    (pkg / "low.py").write_text("import math\n")
    assert find_cycle(import_graph(pkg)) is None
