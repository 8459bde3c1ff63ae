"""The house: no package or module of the project imports itself in a circle.

Every import counts, those inside functions too (a lazy import only hides a cycle until
the function runs).
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("controller", "detector", "sim", "synth_data", "uvdar")


def module_graph(root: Path = REPO) -> dict[str, set[str]]:
    """Module -> the project modules it imports."""
    graph: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in (root / pkg).rglob("*.py"):
            rel = path.relative_to(root).with_suffix("")
            name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            edges = graph.setdefault(name, set())
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
                elif isinstance(node, ast.Import):
                    targets = [a.name for a in node.names]
                else:
                    continue
                # "from pkg import name" is an edge only where name is a module; a module
                # importing its own package (whose __init__ re-exports it) is no cycle
                edges.update(t for t in targets if t.split(".")[0] in PACKAGES and t != name
                             and not name.startswith(t + "."))
    return {m: {t for t in e if t in graph} for m, e in graph.items()}


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for nxt in graph[todo.pop()] - seen:
            seen.add(nxt)
            todo.append(nxt)
    return seen


def cycles(graph: dict[str, set[str]]) -> list[str]:
    """The modules that reach themselves."""
    return sorted(m for m in graph if m in reachable(graph, m))


def test_no_module_imports_itself_through_others():
    assert cycles(module_graph()) == []


def test_the_check_finds_a_cycle(tmp_path):
    for name, body in (("a", "from sim import b\n"), ("b", "def f():\n    import sim.a\n")):
        (tmp_path / "sim").mkdir(exist_ok=True)
        (tmp_path / "sim" / f"{name}.py").write_text(body)
    assert cycles(module_graph(tmp_path)) == ["sim.a", "sim.b"]


def test_the_sensing_interface_imports_nothing_of_the_engine():
    graph = module_graph()
    for name in ("sim.sensing", "sim.sensing_model", "sim.sensing_render", "controller.tracking"):
        assert "sim.engine" not in reachable(graph, name), name


def test_the_packages_import_what_the_design_allows():
    """DESIGN.md: nothing imports sim; controller imports none of the other four; uvdar none
    of them; synth_data and detector only uvdar."""
    allowed = {"controller": set(), "uvdar": set(), "synth_data": {"uvdar"}, "detector": {"uvdar"},
               "sim": set(PACKAGES)}
    wrong = sorted((m, t) for m, targets in module_graph().items() for t in targets
                   if t.split(".")[0] != m.split(".")[0] and t.split(".")[0] not in allowed[m.split(".")[0]])
    assert wrong == []
