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
                  "jaxnav.diagnose", "jaxnav.ablation", "jaxnav.__main__")),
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


def _module_names(tree: ast.Module) -> set[str]:
    """The names a module defines or imports at any level (classes, functions, assignments, imports)."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.ClassDef | ast.FunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def unannotated_reads(path: Path) -> list[str]:
    """Where a function of ``path`` takes a parameter with no annotation, or one naming what the module neither
    defines nor imports: an object read by duck typing, a dependency no import shows."""
    import builtins

    tree = ast.parse(path.read_text(), filename=str(path))
    known = _module_names(tree) | set(dir(builtins))
    bad = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef):
            continue
        a = node.args
        params = a.posonlyargs + a.args + a.kwonlyargs + [p for p in (a.vararg, a.kwarg) if p is not None]
        for param in params:
            if param.arg in ("self", "cls"):
                continue
            if param.annotation is None:
                bad.append(f"{path.name}:{node.lineno} {node.name}({param.arg}): no annotation")
                continue
            names = {n.id for n in ast.walk(param.annotation) if isinstance(n, ast.Name)}
            if names - known:
                bad.append(f"{path.name}:{node.lineno} {node.name}({param.arg}): {sorted(names - known)}")
    return bad


def test_what_reporting_reads_is_visible_to_the_layer_test():
    """Reporting reads only its own types, the core's and plain values: every parameter of every function in
    ``jaxnav/reporting`` is annotated with names its module defines or imports, so an object of a higher layer read
    by duck typing (as the evaluation's report once was) cannot hide from :func:`test_no_upward_import`."""
    bad = [line for path in sorted((PACKAGE / "reporting").glob("*.py")) for line in unannotated_reads(path)]
    assert not bad, "\n".join(bad)


def test_unannotated_reads_finds_duck_typing(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("from pathlib import Path\n\ndef f(ev, p: Path, q: 'x') -> str:\n    return ev.name\n\n"
                   "def g(x: Evaluation) -> None:\n    pass\n")
    assert unannotated_reads(src) == ["m.py:3 f(ev): no annotation", "m.py:6 g(x): ['Evaluation']"]
