"""The server's modules import each other in one direction only (no cycle, lazy imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

import heritage_nerf.server as server_pkg

SERVER = Path(server_pkg.__file__).parent
PKG = "heritage_nerf.server"


def _graph() -> dict[str, set[str]]:
    """``{module: server modules it imports}``, every import statement counted, lazy ones too."""
    mods = {p.stem for p in SERVER.glob("*.py") if p.stem != "__init__"}
    graph: dict[str, set[str]] = {}
    for m in mods:
        seen: set[str] = set()
        for node in ast.walk(ast.parse((SERVER / f"{m}.py").read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                if node.module == PKG:  # from heritage_nerf.server import stages
                    seen |= {a.name for a in node.names if a.name in mods}
                elif node.module.startswith(PKG + "."):
                    seen.add(node.module.split(".")[2])
            elif isinstance(node, ast.Import):
                seen |= {a.name.split(".")[2] for a in node.names if a.name.startswith(PKG + ".")}
        graph[m] = seen & mods - {m}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_server_imports_have_no_cycle():
    cycle = _cycle(_graph())
    assert cycle is None, "server modules import each other in a cycle: " + " -> ".join(cycle)


def test_routes_take_shared_helpers_from_deps():
    graph = _graph()
    for m in (m for m in graph if m.startswith("routes_")):
        assert "app" not in graph[m], f"{m} imports app.py: take platform_of etc. from server/deps.py"
        assert not {n for n in graph[m] if n.startswith("routes_")}, f"{m} imports another route module"
    assert "jobs" not in graph["stages"] and "stages" not in graph["evaluate"]


def test_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
