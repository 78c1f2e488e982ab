"""The packages import one way: robots < control < twin < learning < cli."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS: tuple[str, ...] = ("robots", "control", "twin", "learning", "cli")
RANK = {name: i for i, name in enumerate(LAYERS)}
# "package.module:function" strings that importlib resolves are imports too.
_ENTRY = re.compile(r"^(" + "|".join(LAYERS) + r")(\.\w+)+(:\w+)?$")


def _modules() -> dict[str, Path]:
    found = {}
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _imports(path: Path, *, top_level_only: bool = False) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path``, with importlib's string entries."""
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if top_level_only else ast.walk(tree)
    out = []
    for node in nodes:
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out += [(node.lineno, node.module)] + [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
        elif not top_level_only and isinstance(node, ast.Constant) and isinstance(node.value, str):
            if _ENTRY.match(node.value):
                out.append((node.lineno, node.value.split(":")[0]))
    return out


def _layer(module: str) -> str:
    return module.split(".")[0]


@pytest.mark.parametrize("module", sorted(_modules()))
def test_no_module_imports_a_higher_layer(module):
    path = _modules()[module]
    own = RANK[_layer(module)]
    upward = [
        f"{path.relative_to(ROOT)}:{line} imports {name}"
        for line, name in _imports(path)
        if _layer(name) in RANK and RANK[_layer(name)] > own
    ]
    assert not upward, "imports against " + " < ".join(LAYERS) + ":\n" + "\n".join(upward)


def _imported_modules(path: Path, modules: dict[str, Path]) -> set[str]:
    """The project's modules ``path`` imports: at load time, inside functions, and by
    importlib's strings. ``from pkg import mod`` is the module ``pkg.mod`` (the package's
    ``__init__`` runs first, but importing a sibling is no circle through it);
    ``from pkg import name`` is ``pkg``."""
    tree = ast.parse(path.read_text(), str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names += [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module for a in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and _ENTRY.match(node.value):
            names.append(node.value.split(":")[0])
    found = set()
    for name in names:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name:
            found.add(name)
    return found


def _import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    return {module: _imported_modules(path, modules) - {module} for module, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    def cycle_from(start: str) -> list[str] | None:
        stack, seen = [(start, [start])], set()
        while stack:
            node, trail = stack.pop()
            for nxt in sorted(graph.get(node, ())):
                if nxt == start:
                    return trail + [start]
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, trail + [nxt]))
        return None

    return [c for m in sorted(graph) if (c := cycle_from(m))]


@pytest.mark.slow
def test_no_modules_import_each_other_in_a_circle():
    cycles = _cycles(_import_graph(_modules()))
    assert not cycles, "import circles (at load time or inside functions):\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_circle_test_sees_a_circle_through_an_import_inside_a_function(tmp_path):
    (tmp_path / "a.py").write_text("import robots.b\n")
    (tmp_path / "b.py").write_text("def f():\n    from robots.a import g\n")
    modules = {"robots.a": tmp_path / "a.py", "robots.b": tmp_path / "b.py"}
    assert _cycles(_import_graph(modules)) == [["robots.a", "robots.b", "robots.a"], ["robots.b", "robots.a", "robots.b"]]


def test_the_layering_test_sees_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from learning.evl.smbi import Smbi\n")
    assert [name for _, name in _imports(bad)] == ["learning.evl.smbi", "learning.evl.smbi.Smbi"]


# Inside learning/: its errors below all, then the reward model, the learner, the study;
# the package's own __init__ and bench, which gather all three, above them.
ROOMS: tuple[str, ...] = ("learning.errors", "learning.evl", "learning.agent", "learning.study")


def _room_rank(module: str) -> int:
    for i, room in enumerate(ROOMS):
        if module == room or module.startswith(room + "."):
            return i
    return len(ROOMS)


@pytest.mark.parametrize("module", sorted(m for m in _modules() if _layer(m) == "learning"))
def test_no_learning_module_imports_a_later_room(module):
    path = _modules()[module]
    own = _room_rank(module)
    against = [
        f"{path.relative_to(ROOT)}:{line} imports {name}"
        for line, name in _imports(path)
        if _layer(name) == "learning" and _room_rank(name) > own
    ]
    assert not against, "imports against " + " < ".join(ROOMS) + ":\n" + "\n".join(against)


def test_the_room_order_ranks_a_study_import_from_the_agent_above_it():
    assert _room_rank("learning.agent.ppo") < _room_rank("learning.study.session") < _room_rank("learning")
