"""The package's modules import each other without a circle, and so do the benchmark harness's
(benchmarking/pfm_benchmark, a distribution of its own), which the package never imports.

The graph is built from the import statements of the package's own modules (functions'
local imports and ``TYPE_CHECKING`` blocks included): a circle there means two modules that
cannot be understood, or changed, one without the other.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = "lerobot_pointflowmatch"
ROOT = Path(__file__).resolve().parents[2] / PACKAGE
HARNESS = Path(__file__).resolve().parents[2] / "benchmarking" / "pfm_benchmark"


def module_names(root: Path = ROOT) -> dict[str, Path]:
    """Dotted name -> file of every module of the package at ``root`` (a package is its ``__init__``)."""
    names = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def imports_of(name: str, path: Path, modules: set[str]) -> set[str]:
    """The package modules that ``name``'s import statements name."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package
                anchor = name.split(".")[: len(name.split(".")) - node.level + (1 if is_package else 0)]
                base = ".".join([*anchor, *([base] if base else [])])
            # ``from a import b``: the submodule a.b when there is one, else a itself.
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        else:
            continue
        found.update(t for t in targets if t in modules and t != name)
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    names = module_names(root)
    return {name: imports_of(name, path, set(names)) for name, path in names.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in graph:
        if node not in index:
            visit(node)
    return found


def test_the_graph_sees_the_packages_imports():
    graph = import_graph()
    assert f"{PACKAGE}.flows.cfm" in graph[f"{PACKAGE}.flows.cfm_so3"]
    assert f"{PACKAGE}.flows" in graph[f"{PACKAGE}.policy.configuration_pointflowmatch"]
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circle():
    found = circles(import_graph())
    assert not found, "import circles: " + "; ".join(" <-> ".join(c) for c in found)


def test_objectives_know_nothing_of_the_policy():
    graph = import_graph()
    flows = [name for name in graph if name.startswith(f"{PACKAGE}.flows")]
    assert flows
    for name in flows:
        assert not {m for m in graph[name] if m.startswith(f"{PACKAGE}.policy")}, name


def test_the_harness_has_no_import_circle():
    graph = import_graph(HARNESS)
    assert "pfm_benchmark.record" in graph["pfm_benchmark.subrun"]  # the graph sees the harness
    found = circles(graph)
    assert not found, "import circles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_package_never_imports_the_harness():
    for name, path in module_names().items():
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                targets = [node.module or ""]
            assert not any(t.split(".")[0] == "pfm_benchmark" for t in targets), name
