"""The dataset format a lab fills: reading, validation with file:line, writing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from ards.completion.dataset import DatasetError, DatasetWriter, read_dataset


def write_lines(root: Path, *records: object) -> None:
    root.mkdir(parents=True, exist_ok=True)
    (root / "annotations.jsonl").write_text(
        "\n".join(r if isinstance(r, str) else json.dumps(r) for r in records) + "\n"
    )


def square(n: int = 4) -> list[list[float]]:
    a = np.arange(n) * 2 * np.pi / n
    return np.stack([50 + 20 * np.cos(a), 50 + 20 * np.sin(a)], axis=1).tolist()


def test_writer_and_reader_round_trip(tmp_path: Path) -> None:
    img = np.full((100, 120, 3), 90, np.uint8)
    with DatasetWriter(tmp_path / "ds", info={"source": "test"}) as w:
        w.add(img, square(), [0.1, 0.2, 0.3, 0.95], meta={"egg_seed": 7})
        w.add(img, square(), [0.0, 0.0, 1.0, 1.0], ext=".jpg")
    samples = read_dataset(tmp_path / "ds")
    assert [s.image.name for s in samples] == ["img_00000.png", "img_00001.jpg"]
    assert np.allclose(samples[0].levels, [0.1, 0.2, 0.3, 0.95])
    assert np.allclose(samples[0].points_px, square(), atol=1e-3)
    assert samples[0].meta == {"egg_seed": 7} and samples[1].meta == {}
    assert np.array_equal(samples[0].load_image(), img)  # PNG is lossless
    assert json.loads((tmp_path / "ds" / "dataset.json").read_text()) == {"source": "test"}


def test_a_lab_dataset_with_blank_lines_and_subdirectories(tmp_path: Path) -> None:
    import cv2

    (tmp_path / "ds" / "day1").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "ds" / "day1" / "a.jpg"), np.zeros((80, 80, 3), np.uint8))
    write_lines(
        tmp_path / "ds", {"image": "day1/a.jpg", "points_px": square(), "levels": [0.5] * 4}, ""
    )
    (s,) = read_dataset(tmp_path / "ds")
    assert s.image == tmp_path / "ds" / "day1" / "a.jpg"


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ("{oops", "not valid JSON"),
        ({"points_px": square(), "levels": [0] * 4}, "missing 'image'"),
        ({"image": "a.png", "points_px": square(), "levels": [0] * 3}, "3 levels for 4 points"),
        (
            {"image": "a.png", "points_px": square(), "levels": [0, 0, 0, 1.5]},
            "level 1.5 outside 0..1",
        ),
        ({"image": "a.png", "points_px": [[1, 2]], "levels": [0]}, ">= 3 [x, y] pairs"),
        ({"image": "a.png", "points_px": square(), "levels": ["x"] * 4}, "must be numbers"),
        ({"image": "missing.png", "points_px": square(), "levels": [0] * 4}, "does not exist"),
    ],
)
def test_bad_lines_name_file_and_line(tmp_path: Path, record: object, message: str) -> None:
    import cv2

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((80, 80, 3), np.uint8))
    good = {"image": "a.png", "points_px": square(), "levels": [0.2] * 4}
    write_lines(tmp_path, good, record)
    with pytest.raises(DatasetError) as exc:
        read_dataset(tmp_path)
    assert "annotations.jsonl:2" in str(exc.value) and message in str(exc.value)


def test_empty_and_missing(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        read_dataset(tmp_path)
    write_lines(tmp_path, "")
    with pytest.raises(DatasetError, match="no samples"):
        read_dataset(tmp_path)
