"""The Python constants, stubs and channel registry generated from lcm_types/ at build time
(lcm_types/gen_python.py) match their sources, and nothing restates them by hand."""

from __future__ import annotations

import csv
import importlib
import re
import shutil
import subprocess
import sys
from enum import IntEnum
from pathlib import Path

import ards_msgs
import pytest
from ards import arm_guard, channels, proto
from ards.workflow.machine import Phase
from ards_msgs import channels as generated_channels
from ards_msgs import enums

ROOT = Path(__file__).resolve().parents[1]
LCM_TYPES = ROOT / "lcm_types"
INSTALLED = Path(ards_msgs.__file__).parent
GENERATED = ["enums.py", "channels.py", "__init__.pyi", "py.typed"]


def lcm_classes() -> dict[str, type]:
    names = sorted(p.stem for p in LCM_TYPES.glob("*.lcm"))
    return {n: getattr(importlib.import_module(f"ards_msgs.{n}"), n) for n in names}


def run_generator(package_dir: Path, csv_path: Path, hpp: Path) -> subprocess.CompletedProcess[str]:
    """lcm_types/gen_python.py as the build runs it."""
    args = ["--package-dir", str(package_dir), "--channels", str(csv_path)]
    args += ["--hpp-template", str(LCM_TYPES / "channels.hpp.in"), "--hpp-out", str(hpp)]
    return subprocess.run(
        [sys.executable, str(LCM_TYPES / "gen_python.py"), *args], capture_output=True, text=True
    )


def test_installed_files_are_what_the_sources_generate_now(tmp_path: Path) -> None:
    """A fresh lcm-gen + gen_python.py run on the source tree gives byte-identical files: the
    build is not stale and the generator is deterministic."""
    lcm_gen = shutil.which("lcm-gen", path=str(Path(sys.executable).parent))
    assert lcm_gen, "lcm-gen of the lcm wheel is not next to this interpreter"
    subprocess.run(
        [lcm_gen, "-p", "--ppath", str(tmp_path), *sorted(map(str, LCM_TYPES.glob("*.lcm")))],
        check=True,
    )
    hpp = tmp_path / "channels.hpp"
    gen = run_generator(tmp_path / "ards_msgs", LCM_TYPES / "channels.csv", hpp)
    assert gen.returncode == 0, gen.stderr
    stubs = [f"{n}.pyi" for n in lcm_classes()]
    for name in GENERATED + stubs:
        fresh, installed = tmp_path / "ards_msgs" / name, INSTALLED / name
        assert installed.is_file(), f"{name} is not installed in {INSTALLED}"
        assert fresh.read_bytes() == installed.read_bytes(), f"{name} is stale: rebuild"
    assert 'ChannelInfo{"FORCE", "force_sample_t", 128.0, true, true}' in hpp.read_text()


def test_every_constant_of_every_type_is_one_enum_member_and_back() -> None:
    seen = set()
    for type_name, cls in lcm_classes().items():
        for attr, value in vars(cls).items():
            m = re.fullmatch(r"([A-Z][A-Z0-9]*)_([A-Z0-9_]+)", attr)
            if not m or attr in cls.__slots__:
                continue
            prefix, member = m.groups()
            group = "".join(p.capitalize() for p in type_name.removesuffix("_t").split("_"))
            group += prefix.capitalize()
            enum = getattr(enums, group)
            assert issubclass(enum, IntEnum) and enum[member] == value, (type_name, attr)
            seen.add((group, member))
    every = {(g, m.name) for g in enums.__all__ for m in getattr(enums, g)}
    assert every == seen  # and no enum member without its constant
    assert enums.WorkflowStatePhase.PALPATION == ards_msgs.workflow_state_t.PHASE_PALPATION


def test_the_hand_copies_are_gone() -> None:
    """Phase, the detector's states, the guard's status bit and the protocol version are the
    generated ones (today's values pinned, so a change of the wire is a visible change)."""
    assert Phase is enums.WorkflowStatePhase
    assert [p.name for p in Phase][:3] == ["IDLE", "BASELINE", "DRILLING"]
    assert Phase.PAUSED == 8
    assert arm_guard.STATUS_SATURATED is enums.ForceSampleStatus.SATURATED
    header = (ROOT / "firmware_proto/include/ards_fw/proto.h").read_text()
    m = re.search(r"^#define ARDS_PROTO_VERSION (\d+)u?$", header, re.M)
    assert m and proto.PROTO_VERSION == int(m.group(1)) == 1


def test_vision_states_are_the_generated_ones() -> None:
    vision = pytest.importorskip("ards.vision", reason="the C++ vision core is not built here")
    assert vision.STATE_DETACHABLE is enums.DeflectionState.DETACHABLE
    assert vision.STATE_INVALID == ards_msgs.deflection_t.STATE_INVALID
    assert vision.STATE_NAMES == {0: "non_detachable", 1: "detachable", 2: "invalid"}


def test_channels_are_real_attributes_matching_the_csv() -> None:
    text = (LCM_TYPES / "channels.csv").read_text().splitlines()
    rows = list(csv.reader(ln for ln in text if ln.strip() and not ln.startswith("#")))
    assert [r[0] for r in rows] == list(channels.registry())
    assert "__getattr__" not in vars(channels)  # the names are attributes, not a lookup
    for name, type_name, rate, logged, auth in rows:
        assert getattr(channels, name) == name == getattr(generated_channels, name)
        ch = channels.channel(name)
        assert (ch.type_name, ch.rate_hz, ch.logged, ch.authenticated) == (
            type_name,
            float(rate),
            logged == "1",
            auth == "1",
        )
        assert ch.msg_class.__name__ == type_name
    with pytest.raises(AttributeError):
        _ = channels.NOT_A_CHANNEL  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("row", "error"),
    [
        ("FORCE,no_such_t,128,1,1", "channel FORCE names type 'no_such_t'"),
        ("FORCE,force_sample_t,128,1", "needs 5 columns"),
        ("force,force_sample_t,128,1,1", "must be an upper-case identifier"),
        ("FORCE,force_sample_t,128,yes,1", "logged and auth must be 0 or 1"),
    ],
)
def test_a_bad_registry_row_stops_the_build(tmp_path: Path, row: str, error: str) -> None:
    """The generator, run by the build, refuses the row with a one-line reason."""
    bad = tmp_path / "channels.csv"
    bad.write_text(f"# a comment\n{row}\n")
    pkg = shutil.copytree(INSTALLED, tmp_path / "ards_msgs", ignore=shutil.ignore_patterns("__py*"))
    gen = run_generator(pkg, bad, tmp_path / "channels.hpp")
    assert gen.returncode != 0
    assert error in gen.stderr and not (tmp_path / "channels.hpp").exists()
