"""The package's layers point one way and its modules import no cycle.

Every ``import`` of a ``fem_flag`` module (at the top of a module or inside a function) is read
from the source with :mod:`ast`; a module may import from its own layer or a lower one only, in
the order of the README's Architecture section.  Inside one layer the module graph must be
acyclic.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "fem_flag"

#: Layer of each top-level part of the package, bottom first (README, Architecture).
LAYER = {
    "kernels": 0, "analytic": 0, "stats": 0, "numbers": 0, "provenance": 0, "errors": 0,
    "presets": 0, "data": 0,
    "fem": 1, "mesh": 2, "polymer": 3, "scene": 4, "scenes": 4, "operations": 5,
    "cases": 6, "models": 7, "auto": 7, "driver": 8, "plan": 8, "io": 9, "viz": 9,
    "runner": 10, "figures": 10, "studies": 10, "cli": 10, "sweep": 10, "__init__": 11,
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """The fem_flag modules ``path`` imports (absolute names)."""
    tree = ast.parse(path.read_text())
    name = _module_name(path)
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "fem_flag"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "fem_flag":
                out.add(mod)
                out |= {f"{mod}.{a.name}" for a in node.names}  # `from pkg import module`
    return out


def _layer(module: str) -> int:
    parts = module.split(".")
    return LAYER["__init__"] if len(parts) == 1 else LAYER[parts[1]]


def _graph() -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    names = {_module_name(f) for f in files}
    return {_module_name(f): {m for m in _imports(f) if m in names} - {_module_name(f)} for f in files}


def test_every_part_has_a_layer():
    tops = {p.stem for p in PACKAGE.iterdir() if (p.suffix == ".py" or p.is_dir()) and p.name != "__pycache__"}
    assert tops <= set(LAYER), tops - set(LAYER)


def test_imports_point_down_the_layers():
    bad = [(src, dst) for src, dsts in _graph().items() for dst in dsts
           if _layer(dst) > _layer(src) and not src.startswith(dst + ".")]
    assert not bad, bad


def test_no_import_cycle():
    graph = _graph()
    # a package's __init__ re-exporting its modules is not a cycle with them
    edges = {s: {d for d in ds if not d.startswith(s + ".") and not s.startswith(d + ".")} for s, ds in graph.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(node, stack):
        state[node] = 1
        for nxt in edges.get(node, ()):
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for n in sorted(edges):
        if n not in state:
            visit(n, [n])
    assert not cycles, cycles[:3]
