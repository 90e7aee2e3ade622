"""The supervisor's side never sees the simulator's ground truth.

The workflow, planner, vision, completion and services packages run against the real rig as they
do against the simulator, so none of them may import ``sim_devices`` (the world, its scorer, its
cameras): not at import time, and not lazily inside a function either.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import ards

# The sampler too: it is the Raspberry Pi's package, and reaches the emulated chip of
# ``--source sim`` through an entry point the simulator registers.
GUARDED = ("workflow", "planner", "vision", "completion", "services", "sampler")
ARDS_DIR = Path(ards.__file__).parent
PACKAGES = [f"ards.{name}" for name in GUARDED if (ARDS_DIR / name / "__init__.py").is_file()]
SIM = "sim_devices"


def is_sim(module: str | None) -> bool:
    return module is not None and (module == SIM or module.startswith(SIM + "."))


def test_the_guarded_packages_exist():
    assert len(PACKAGES) == len(GUARDED), PACKAGES


def test_importing_the_supervisor_side_loads_no_simulator_module(tmp_path):
    # Every module of every guarded package, in a fresh interpreter (nothing imported before).
    code = f"""
import importlib, json, pkgutil, sys
failed = {{}}
for name in {PACKAGES!r}:
    pkg = importlib.import_module(name)
    for info in pkgutil.walk_packages(pkg.__path__, name + "."):
        try:
            importlib.import_module(info.name)
        except ImportError as exc:  # an optional dependency; the source scan still covers it
            failed[info.name] = str(exc)
sim = sorted(m for m in sys.modules if m == {SIM!r} or m.startswith({SIM!r} + "."))
print(json.dumps({{"sim": sim, "failed": failed, "loaded": sorted(sys.modules)}}))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    got = json.loads(out.stdout)
    assert got["sim"] == [], got["sim"]
    assert got["failed"] == {}, got["failed"]
    assert set(PACKAGES) <= set(got["loaded"])


def sim_imports(path: Path) -> list[str]:
    """Every import of sim_devices in a source file, wherever it is (module level or in a
    function), including importlib.import_module("sim_devices...") and __import__."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [f"{path}:{node.lineno}" for a in node.names if is_sim(a.name)]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and is_sim(node.module):
            found.append(f"{path}:{node.lineno}")
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            arg = node.args[0]
            if (
                name in ("import_module", "__import__", "find_spec")
                and isinstance(arg, ast.Constant)
                and isinstance(arg.value, str)
                and is_sim(arg.value)
            ):
                found.append(f"{path}:{node.lineno}")
    return found


def test_no_supervisor_source_imports_the_simulator():
    sources = [p for name in GUARDED for p in sorted((ARDS_DIR / name).rglob("*.py"))]
    assert len(sources) > 20
    found = [hit for p in sources for hit in sim_imports(p)]
    assert found == []


def test_the_source_scan_catches_lazy_imports(tmp_path):
    p = tmp_path / "m.py"
    p.write_text(
        "import os\n"
        "def f():\n"
        "    from sim_devices import scorer\n"
        "    import sim_devices.world as w\n"
        "    return importlib.import_module('sim_devices.rendering'), __import__('sim_devices')\n"
        "from sim_devices_x import y\n"  # another package whose name merely starts the same
    )
    assert [hit.rsplit(":", 1)[1] for hit in sim_imports(p)] == ["3", "4", "5", "5"]
