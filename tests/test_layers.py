"""The package's layers: no module imports a module of a higher layer, and no import cycle.

The layer order is written here once (``docs/architecture.md`` points at it). Every ``import`` of a
``jaxnav`` module counts, function-level ones included. Imports inside one layer are allowed, but not in
a cycle between modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "jaxnav"

# Lowest first. A module belongs to the first entry whose prefix matches it (a module or a room).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("core", ("jaxnav.moves", "jaxnav.errors", "jaxnav.fileio", "jaxnav.cli", "jaxnav.progress")),
    ("ground truth", ("jaxnav.planning.optimal",)),  # A* and distance fields on bool grids: maps use them
    ("maps", ("jaxnav.maps",)),
    ("sim", ("jaxnav.sim",)),
    ("planning", ("jaxnav.planning",)),
    ("data", ("jaxnav.data",)),
    ("agents", ("jaxnav.agents",)),  # the networks, the knowledge window, and the agents by name (agents.registry)
    ("training", ("jaxnav.training",)),
    ("reporting", ("jaxnav.reporting",)),
    ("evaluation", ("jaxnav.evaluation",)),
    ("robot", ("jaxnav.robot",)),  # the laser-scanner robot: its own world, scanner, data, trainer and report
    ("front door", ("jaxnav.api",)),  # make, load_agent, problems, rollout, plot_paths (``import jaxnav``)
    ("commands", ("jaxnav.train", "jaxnav.evaluate", "jaxnav.astar", "jaxnav.generate", "jaxnav.dataset",
                  "jaxnav.diagnose", "jaxnav.__main__")),
    ("testing", ("jaxnav.testing",)),  # the slow twins: may import anything; nothing of the package imports them
)


def module_name(path: Path) -> str:
    """The dotted name of a file of the package."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> int | None:
    """The index in :data:`LAYERS` of ``module`` (None: the package itself)."""
    for i, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    return None


def imports_of(path: Path, modules: set[str]) -> set[str]:
    """The package modules ``path`` imports anywhere in its body (``from x import name`` of a module counts x.name)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = [f"{node.module}.{a.name}" for a in node.names]
            names = [n for n in subs if n in modules] or [node.module]
            if len(names) < len(subs) and names != [node.module]:
                names.append(node.module)
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name and name != "jaxnav":
                found.add(name)
    return found


def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
    modules = set(files)
    return {m: imports_of(p, modules) - {m} for m, p in files.items()}


def test_every_module_has_a_layer():
    unplaced = [m for m in graph() if m != "jaxnav" and layer_of(m) is None]
    assert not unplaced, f"modules missing from LAYERS: {unplaced}"


def test_no_upward_import():
    bad = []
    for mod, deps in graph().items():
        here = layer_of(mod)
        for dep in deps:
            there = layer_of(dep)
            if here is not None and there is not None and there > here:
                bad.append(f"{mod} ({LAYERS[here][0]}) imports {dep} ({LAYERS[there][0]})")
    assert not bad, "upward imports:\n" + "\n".join(sorted(bad))


def test_the_agents_by_name_are_one_registry_below_their_users():
    """``jaxnav.agents.registry`` builds every agent by name, in the agents' layer: the front door and the evaluation
    both reach it, and the front door builds no agent through the evaluation."""
    edges = graph()
    assert LAYERS[layer_of("jaxnav.agents.registry")][0] == "agents"
    assert "jaxnav.agents.registry" in edges["jaxnav.api"] and "jaxnav.agents.registry" in edges[
        "jaxnav.evaluation.experiments"]
    assert not [m for m in edges["jaxnav.api"] if m.startswith("jaxnav.evaluation")]


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``edges`` as a list of modules (first == last), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("edges, cyclic", [
    ({"a": {"b"}, "b": {"c"}, "c": set()}, False),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True),
    ({"a": {"a2"}, "a2": {"b"}, "b": {"a2"}}, True),
])
def test_find_cycle_finds_cycles(edges, cyclic):
    assert (find_cycle(edges) is not None) == cyclic


def test_imports_of_sees_function_level_imports(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def f():\n    from jaxnav.sim import bank\n    import jaxnav.moves\n")
    assert imports_of(path, {"jaxnav.sim.bank", "jaxnav.moves", "jaxnav.sim"}) == {"jaxnav.sim.bank", "jaxnav.moves"}
