"""The simulator's layout: rooms that import only downwards, imports at module top, one seam.

Read from the source (no imports): every ``sim_devices`` module is listed in its README; the
rooms form a stack in which a module imports only from rooms below it (so there is no cycle);
imports sit at module top except those of optional dependencies; and no module outside
``world.py`` reads or writes a ``World``'s private fields.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "sim_devices"
# Bottom to top; a module may import from its own room and the rooms below it.
STACK = [
    {"params"},
    {"profiles"},  # the specimen profiles: WorldConfig TOMLs
    {"physics"},
    {"scenarios"},
    {"state"},
    {"devices", "rendering", "scoring"},
    {"world"},
    {"scripted", "rig"},
]
RANK = {room: i for i, rooms in enumerate(STACK) for room in rooms}
# Imported where they are used: compiled or dev-only dependencies that a module must load
# without (the firmware's shared library, QEMU's monitor protocol).
LAZY_OK = {"ards_fw", "qemu.qmp.legacy"}
WORLD_PRIVATE = {"_q", "_f_now", "_f_prev", "_geo", "_groove", "_flap", "_truth", "_contact"}


def modules() -> dict[str, Path]:
    out = {}
    for p in sorted(ROOT.rglob("*.py")):
        parts = p.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts:
            out[".".join(parts)] = p
    return out


def imported(tree: ast.AST) -> list[tuple[ast.AST, str]]:
    """(node, dotted name under sim_devices) for every sim_devices import in ``tree``."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for n in names:
            if n.startswith("sim_devices."):
                out.append((node, n.removeprefix("sim_devices.")))
    return out


def test_every_module_is_in_the_readme() -> None:
    readme = (ROOT / "README.md").read_text()
    missing = [
        name
        for name, p in modules().items()
        if p.name != "__init__.py" and f"`{p.relative_to(ROOT).as_posix()}`" not in readme
    ]
    assert missing == []


def test_rooms_import_only_downwards() -> None:
    mods = modules()
    assert {name.split(".")[0] for name in mods} == set(RANK)
    upward = []
    for name, p in mods.items():
        here = RANK[name.split(".")[0]]
        for node, target in imported(ast.parse(p.read_text())):
            room = target.split(".")[0]
            if room in RANK and RANK[room] > here:
                upward.append(f"{p.name}:{node.lineno} imports sim_devices.{target}")
    assert upward == []


def test_no_module_cycle_within_a_room() -> None:
    mods = modules()
    graph = {
        name: {t for _, t in imported(ast.parse(p.read_text())) if t in mods and t != name}
        for name, p in mods.items()
    }
    done: set[str] = set()

    def visit(name: str, path: list[str]) -> None:
        if name in path:
            pytest.fail("import cycle: " + " -> ".join([*path[path.index(name) :], name]))
        if name in done:
            return
        for nxt in graph[name]:
            visit(nxt, [*path, name])
        done.add(name)

    for name in graph:
        visit(name, [])


def test_imports_are_at_module_top() -> None:
    inner = []
    for p in modules().values():
        for fn in ast.walk(ast.parse(p.read_text())):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    names = {a.name for a in node.names}
                elif isinstance(node, ast.ImportFrom):
                    names = {node.module or ""}
                else:
                    continue
                if not names <= LAZY_OK:
                    inner.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert inner == []


def test_only_the_world_touches_its_private_fields() -> None:
    """Readers go through World.state(); a ``something._groove`` outside world.py (other than
    on ``self``), in the simulator, the host package, the tests or the benchmarks, is a reader
    reaching past the seam."""
    repo = ROOT.parent
    sources = [p for p in modules().values() if p.name != "world.py"] + [
        p for d in ("host_py", "tests", "bench") for p in sorted((repo / d).rglob("*.py"))
    ]
    assert len(sources) > 100
    found = []
    for p in sources:
        for node in ast.walk(ast.parse(p.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and node.attr in WORLD_PRIVATE
                and not (isinstance(node.value, ast.Name) and node.value.id == "self")
            ):
                found.append(f"{p.relative_to(repo)}:{node.lineno} .{node.attr}")
    assert found == []
