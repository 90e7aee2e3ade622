"""Detector settings: the shipped TOML documents the defaults; bad values name field and value."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest
from ards.config import ConfigError
from ards.vision import DEFAULT_CONFIG_PATH, DetectorConfig, load_detector_config


def test_shipped_toml_is_exactly_the_defaults():
    assert load_detector_config(DEFAULT_CONFIG_PATH) == DetectorConfig()
    assert load_detector_config(None) == DetectorConfig()


def test_shipped_toml_sets_every_setting():
    """Every dataclass field appears in the documented file (none left undocumented)."""
    data = tomllib.loads(DEFAULT_CONFIG_PATH.read_text())

    def walk(obj, table, where):
        for f in dataclasses.fields(obj):
            assert f.name in table, f"{where}{f.name} is missing from detector.toml"
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, table[f.name], f"{where}{f.name}.")

    walk(DetectorConfig(), data, "")


def test_partial_file_overrides_only_what_it_sets(tmp_path):
    p = tmp_path / "d.toml"
    p.write_text("[classifier]\nthreshold_mm = 0.2\n[stereo.sgbm]\nnum_disparities = 96\n")
    cfg = load_detector_config(p)
    assert cfg.classifier.threshold_mm == 0.2
    assert cfg.stereo.sgbm.num_disparities == 96
    assert cfg.segmentation == DetectorConfig().segmentation


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[classifier]\nthreshold = 0.2\n", r"classifier\.threshold = 0\.2: unknown setting"),
        ("[classifier]\nmin_inner_px = 'many'\n", r"classifier\.min_inner_px = 'many'"),
        ("[stereo.sgbm]\nblock_size = 4\n", r"stereo\.sgbm\.block_size = 4: must be odd"),
        ("[stereo.sgbm]\nnum_disparities = 40\n", r"num_disparities = 40: must be a multiple"),
        ("[stereo.sgbm]\nmode = 'fast'\n", r"stereo\.sgbm\.mode = 'fast': must be one of"),
        ("[segmentation]\nshell_hsv = [0, 0, 0]\n", r"segmentation\.shell_hsv = \[0, 0, 0\]"),
        ("[segmentation]\nshell_hsv = [0, 0, 0, 200, 255, 255]\n", r"element 3 \(200\)"),
        ("[segmentation]\nexclude_hsv = [[0, 0, 0, 180, 300, 60]]\n", r"exclude_hsv\[0\]"),
        ("[crop]\nhalf_size_mm = 4.5\n", r"crop\.half_size_mm = 4\.5: must exceed"),
        ("[path]\nmode = 'guess'\n", r"path\.mode = 'guess'"),
        ("[path]\ncentre_task_mm = [1.0, 2.0]\n", r"path\.centre_task_mm"),
    ],
)
def test_bad_values_are_refused_naming_field_and_value(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_detector_config(p)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_detector_config(tmp_path / "nope.toml")
