"""``ards sim``: scenarios, scores and calibration files from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def ards(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ards", "sim", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.slow
def test_scenarios_and_score_as_json(tmp_path: Path) -> None:
    r = ards("scenarios", "--json")
    assert r.returncode == 0, r.stderr
    names = [row["name"] for row in json.loads(r.stdout)]
    assert {"fresh", "near-complete-attached", "single-bridge", "detachable"} <= set(names)
    r = ards("score", "--scenario", "over-drilled", "--seed", "3", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["detachable"] and s["membrane_damaged"] and s["case"] == 2
    r = ards("calibrate", "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    paths = json.loads(r.stdout)
    assert Path(paths["stereo"]).read_text().startswith("%YAML")
    assert Path(paths["overview"]).exists()


@pytest.mark.slow
def test_bad_input_is_one_line_and_non_zero(tmp_path: Path) -> None:
    r = ards("score", "--scenario", "boiled")
    assert r.returncode == 2 and "unknown scenario 'boiled'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "w.toml"
    bad.write_text("[drill]\nburr_radius_mm = -1.0\n")
    r = ards("score", "--config", str(bad))
    assert r.returncode == 2 and "drill.burr_radius_mm" in r.stderr
    r = ards("arm", "--fault", "melt@1", "--duration", "0.1", "--lcm-url", "memq://")
    assert r.returncode == 2 and "unknown fault 'melt'" in r.stderr
