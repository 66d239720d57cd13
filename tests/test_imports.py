"""The package's import graph has no circles, and its layers point one way.

The graph is read from the source with ``ast`` (every ``import`` statement, at module
level or inside a function, since a lazy import is a dependency too). An edge
``a -> b`` means module ``a`` imports module ``b`` (``from b import name``, or
``from a_pkg import b`` when ``b`` is a submodule).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "pipeline"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative import
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                targets = [
                    f"{src}.{a.name}" if f"{src}.{a.name}" in modules else src
                    for a in node.names
                ]
            for t in targets:
                while t and t not in modules and "." in t:
                    t = t.rsplit(".", 1)[0]
                if t in modules and t != mod:
                    graph[mod].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_finds_a_planted_circle():
    # the checker itself: a -> b -> c -> a is one circle, d -> a is not part of it
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_reads_real_imports():
    g = import_graph()
    assert "pipeline.model.solver" in g["pipeline.model.simulator"]
    assert "pipeline.errors" in g["pipeline.model.simulator"]


def test_no_import_circles():
    found = cycles(import_graph())
    assert found == [], "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


#: the layers of docs/architecture.md: a part may import its own layer or lower ones
LAYERS = {
    0: (
        "pipeline", "errors", "constants", "schema", "bench_units", "formatting", "atomic",
        "progress", "paths", "config", "campaign", "fit_record", "sensors", "parallel",
        "plotting", "friction_figure", "cycles", "fp_env", "lazy", "options", "information",
    ),
    1: ("ingest",),
    2: ("energy", "model", "identify"),
    3: ("calibrate", "validate"),
    4: ("design", "report"),
    5: ("workflow", "cli", "__main__"),
}
#: pairs of the same or a lower layer that must still not meet: the report
#: draws stored outputs only; validation and design need no calibration code
FORBIDDEN = {
    "report": ("model", "calibrate", "validate"),
    "validate": ("calibrate",),
    "design": ("calibrate",),
}


def part(module: str) -> str:
    """``pipeline.calibrate.fitting`` -> ``calibrate``; ``pipeline`` -> ``pipeline``."""
    bits = module.split(".")
    return bits[1] if len(bits) > 1 else bits[0]


def test_every_part_has_a_layer():
    layer_of = {p: k for k, parts in LAYERS.items() for p in parts}
    assert sorted({part(m) for m in import_graph()} - set(layer_of)) == []


def test_layers_point_down_and_forbidden_pairs_do_not_meet():
    layer_of = {p: k for k, parts in LAYERS.items() for p in parts}
    wrong = []
    for a, targets in import_graph().items():
        for b in targets:
            pa, pb = part(a), part(b)
            if layer_of[pb] > layer_of[pa] or pb in FORBIDDEN.get(pa, ()):
                wrong.append(f"{a} -> {b}")
    assert wrong == []
