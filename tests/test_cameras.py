"""Camera sources of the rig runtime: shared memory (no torn or repeated frames) and OpenCV."""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import pytest
from ards.cameras import open_overview, open_stereo
from ards.cameras.shm import ShmReader, ShmWriter


def name() -> str:
    return f"ards_test_{uuid.uuid4().hex[:8]}"


def test_shm_stereo_newest_frame_once() -> None:
    n = name()
    w = ShmWriter(n, [(4, 6, 3), (4, 6, 3)])
    try:
        src = open_stereo(f"shm:{n}")
        assert src.read() is None  # nothing written yet
        left = np.full((4, 6, 3), 7, np.uint8)
        right = np.full((4, 6, 3), 9, np.uint8)
        w.write(1, 1000, left, right)
        f = src.read()
        assert f is not None and f.seq == 1 and f.utime == 1000
        assert (f.left == 7).all() and (f.right == 9).all()
        assert src.read() is None  # the same frame is not handed out twice
        w.write(2, 2000, left, right)
        w.write(3, 3000, right, left)  # a slow reader sees only the newest
        f = src.read()
        assert f.seq == 3 and (f.left == 9).all()
    finally:
        w.close()


def test_shm_refuses_wrong_shapes_and_missing_segment() -> None:
    n = name()
    w = ShmWriter(n, [(2, 2, 3)])
    try:
        with pytest.raises(ValueError, match="does not fit"):
            w.write(1, 0, np.zeros((3, 2, 3), np.uint8))
        with pytest.raises(ValueError, match="two images"):
            open_stereo(f"shm:{n}")
        ov = open_overview(f"shm:{n}")
        w.write(5, 50, np.ones((2, 2, 3), np.uint8))
        assert ov.read().seq == 5
    finally:
        w.close()
    with pytest.raises(FileNotFoundError, match="no shared-memory camera"):
        ShmReader(name())
    with pytest.raises(ValueError, match="expected shm:NAME"):
        open_stereo("usb")


def test_opencv_stereo_from_video_files(tmp_path: Path) -> None:
    import cv2

    paths = []
    for side, value in (("l", 60), ("r", 120)):
        p = tmp_path / f"{side}.avi"
        vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 20, (96, 54))
        for i in range(5):
            vw.write(np.full((54, 96, 3), value + i, np.uint8))
        vw.release()
        paths.append(str(p))
    src = open_stereo(f"cv:{paths[0]},{paths[1]}", width=None, height=None)
    frames = []
    while (f := src.read()) is not None:
        frames.append(f)
    assert [f.seq for f in frames] == [1, 2, 3, 4, 5]
    assert abs(int(frames[0].left.mean()) - 60) <= 3 and abs(int(frames[0].right.mean()) - 120) <= 3
    with pytest.raises(FileNotFoundError, match="could not be opened"):
        open_stereo(f"cv:{tmp_path / 'none.avi'},{paths[1]}")
