"""The package's rooms: no import cycle, and each stage imports only itself, earlier stages and the leaves."""

from __future__ import annotations

import ast
from pathlib import Path

import mjexplore

PACKAGE = Path(mjexplore.__file__).parent
LEAVES = ("errors", "fileio", "paths", "procpool", "ray_cluster", "validation")
"""Utilities every stage may use (they import no stage)."""
STAGES = ("maps", "world", "sim", "mapping", "planning", "navigation", "decision", "mission", "viz", "envs", "policies",
          "learning", "experiments", "app")
"""The pipeline, in order: a stage imports only the stages before it."""


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """Module -> the mjexplore modules it imports anywhere in its body (function-level imports too)."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        mod = _module(path)
        out = graph.setdefault(mod, set())
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name.startswith("mjexplore"))
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjexplore"):
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
    modules = set(graph)
    return {m: {t for t in targets if t in modules and t != m} for m, targets in graph.items()}


def _stage(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_is_in_a_stage_or_a_leaf():
    loose = sorted(m for m in _imports() if _stage(m) not in (*STAGES, *LEAVES, None))
    assert loose == []


def test_stages_import_only_earlier_stages():
    order = {s: k for k, s in enumerate(STAGES)}
    wrong = []
    for mod, targets in _imports().items():
        here = _stage(mod)
        for t in targets:
            there = _stage(t)
            if there is None or there in LEAVES:
                continue  # the package root and the leaves serve every stage
            if here in LEAVES or (here in order and order[there] > order[here]):
                wrong.append(f"{mod} -> {t}")
    assert sorted(wrong) == []


def test_no_import_cycle():
    graph = _imports()
    parents = {m: m.rsplit(".", 1)[0] for m in graph}
    # a package's __init__ importing its own modules is not a cycle; a module importing its package's __init__ is
    seen, stack, cycles = set(), [], []

    def visit(m: str) -> None:
        if m in stack:
            cycles.append(stack[stack.index(m):] + [m])
            return
        if m in seen:
            return
        seen.add(m)
        stack.append(m)
        for t in graph[m]:
            if parents.get(t) == m or t == parents.get(m):
                continue
            visit(t)
        stack.pop()

    for m in sorted(graph):
        visit(m)
    assert cycles == []
