"""The specimen profiles: the world's (sim_devices.profiles) and the workflow's
(ards.workflow.load_profile); the egg's are today's defaults, and every number says where it
comes from."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from ards.cli.specimen import specimen_names
from ards.config import ConfigError
from ards.workflow import load_config, load_profile, profile_names

from sim_devices import profiles
from sim_devices.params import WorldConfig

ROOT = Path(__file__).resolve().parents[1]
PROFILE_FILES = [
    *sorted((ROOT / "sim_devices" / "profiles").glob("*.toml")),
    *sorted((ROOT / "host_py" / "ards" / "workflow" / "profiles").glob("*.toml")),
]


def test_the_egg_profiles_are_todays_defaults() -> None:
    assert profiles.load("egg") == WorldConfig()
    assert load_profile("egg") == load_config(None)
    assert profiles.names() == profile_names() == ["egg", "mouse-skull"]
    assert specimen_names() == profile_names()  # the CLI's --specimen choices


def test_the_skull_profiles() -> None:
    w, f = profiles.load("mouse-skull"), load_profile("mouse-skull")
    assert w.specimen.name == "mouse-skull" and w.specimen.look == "bone"
    assert w.specimen.path_radius_mm == f.planner.radius_mm == 2.0
    assert 5000 <= w.flap.young_mpa <= 7000  # young mice, nanoindentation
    lo, hi = w.eggs.thickness_min_mm, w.eggs.thickness_max_mm
    assert 0.1 <= lo < hi <= 0.65  # the published range
    assert f.planner.thickness_min_mm <= 0.30 <= f.planner.thickness_max_mm
    # The press stops before its tip could push the flap's edge into the brain's limit.
    assert f.palpation.max_press_depth_mm < w.flap.membrane_tear_mm


def test_errors_name_the_profile_and_field(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown profile"):
        profiles.load("rat")
    with pytest.raises(ConfigError, match="unknown workflow profile"):
        load_profile("rat")
    with pytest.raises(ConfigError, match=r"over.toml: flap.young_mpa = 'x'"):
        profiles.load("mouse-skull", {"flap": {"young_mpa": "x"}}, "over.toml")
    with pytest.raises(ConfigError, match="must be the profile's name"):
        profiles.load("mouse-skull", {"specimen": {"name": "egg"}})
    cfg = profiles.load("mouse-skull", {"eggs": {"tilt_deg": [1.0, 2.0]}})
    assert cfg.eggs.tilt_deg == (1.0, 2.0) and cfg.flap.young_mpa == 6000.0


@pytest.mark.parametrize("path", PROFILE_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_number_in_a_profile_says_where_it_comes_from(path: Path) -> None:
    """A setting with a number carries a comment on its line, or belongs to a run of settings
    that a comment (a comment line, or a commented setting) leads."""
    lines = path.read_text().splitlines()
    setting = re.compile(r"^\s*[a-z][a-z_0-9]*\s*=")
    for i, line in enumerate(lines):
        if not (setting.match(line) and re.search(r"\d", line.split("#")[0])):
            continue
        j = i
        while j >= 0 and setting.match(lines[j]) and "#" not in lines[j]:
            j -= 1
        assert j >= 0 and "#" in lines[j], (
            f"{path.name}:{i + 1}: {line.strip()!r} has no source or assumption"
        )
