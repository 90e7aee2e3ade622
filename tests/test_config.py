"""Config loading names the bad field and value."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
from ards.config import ConfigError, from_mapping, load_toml


@dataclass
class Inner:
    threshold_mm: float = 0.12
    mode: str = field(default="fast", metadata={"choices": ("fast", "slow")})


@dataclass
class Outer:
    points: int = field(default=32, metadata={"min": 4})
    inner: Inner = field(default_factory=Inner)
    crop: list[int] = field(default_factory=lambda: [0, 0, 10, 10])


def test_defaults_and_override(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text("points = 16\n[inner]\nthreshold_mm = 1\n")
    cfg = load_toml(Outer, p)
    assert cfg.points == 16 and cfg.inner.threshold_mm == 1.0 and cfg.inner.mode == "fast"
    assert load_toml(Outer, None) == Outer()


@pytest.mark.parametrize(
    "data, message",
    [
        ({"points": "many"}, "points = 'many': expected int"),
        ({"points": 2}, "points = 2: must be >= 4"),
        ({"inner": {"mode": "warp"}}, "inner.mode = 'warp': must be one of fast, slow"),
        ({"inner": {"thresh": 1}}, "inner.thresh = 1: unknown setting"),
        ({"crop": [1, "a"]}, "crop = \\[1, 'a'\\]: expected list"),
    ],
)
def test_errors_name_field_and_value(data: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_mapping(Outer, data)


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_toml(Outer, tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("points = = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(Outer, bad)


def test_format_metadata_shows_value_and_bounds_so() -> None:
    @dataclass
    class Chip:
        address: int = field(default=0x48, metadata={"min": 0x48, "max": 0x4B, "format": hex})
        mode: int = field(default=1, metadata={"choices": (1, 2), "format": hex})

    with pytest.raises(ConfigError, match=r"^address = 0x50: must be <= 0x4b$"):
        from_mapping(Chip, {"address": 0x50})
    with pytest.raises(ConfigError, match=r"^address = 0x10: must be >= 0x48$"):
        from_mapping(Chip, {"address": 16})
    with pytest.raises(ConfigError, match=r"^mode = 0x3: must be one of 0x1, 0x2$"):
        from_mapping(Chip, {"mode": 3})
    assert from_mapping(Chip, {"address": 0x4B}).address == 0x4B
