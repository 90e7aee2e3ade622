"""Patch extraction: orientation along the path, invariance to scale and rotation, bad input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from ards.completion.patches import PatchSpec, extract_patches, patch_frames, to_input


def circle_points(cx: float, cy: float, r: float, n: int = 32) -> np.ndarray:
    a = np.arange(n) * 2 * math.pi / n
    return np.stack([cx + r * np.cos(a), cy - r * np.sin(a)], axis=1)  # y down the image


def scene(scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A grey image with a dark ring (the groove) and, at each point, a bright marker just
    outside the ring and a dark one ahead of it along the ring."""
    h, w = int(1200 * scale), int(1600 * scale)
    img = np.full((h, w, 3), 128, np.uint8)
    cx, cy, r = 800 * scale, 600 * scale, 440 * scale
    cv2.circle(img, (round(cx), round(cy)), round(r), (60, 60, 60), max(1, round(30 * scale)))
    pts = circle_points(cx, cy, r)
    tangent, radial, _ = patch_frames(pts)
    for p, t, n in zip(pts, tangent, radial):
        out = p + n * 60 * scale
        ahead = p + t * 30 * scale
        cv2.circle(img, (round(out[0]), round(out[1])), round(10 * scale), (250, 250, 250), -1)
        cv2.circle(img, (round(ahead[0]), round(ahead[1])), round(10 * scale), (0, 0, 0), -1)
    return img, pts


def test_patches_follow_the_path() -> None:
    img, pts = scene()
    patches = extract_patches(img, pts)
    assert patches.shape == (32, 32, 32, 3) and patches.dtype == np.uint8
    grey = patches.mean(axis=3)
    # The ring runs along the patch's x axis through its centre row.
    centre_rows = grey[:, 14:18, :].mean(axis=(1, 2))
    assert np.all(centre_rows < grey[:, 4:8, 4:10].mean(axis=(1, 2)) - 30)
    # 60 px outward is 11 patch pixels down; 30 px ahead along the tangent 5.5 to the right.
    step = 0.4 * 440 / 32
    down, right = round(15.5 + 60 / step), round(15.5 + 30 / step)
    left = round(15.5 - 30 / step)
    for g in grey:
        bright = np.unravel_index(np.argmax(g), g.shape)
        assert abs(bright[0] - down) <= 1 and abs(bright[1] - 15.5) <= 1
        assert g[15:17, right].mean() < 25 < 50 < g[15:17, left].mean()  # marker vs bare ring


def test_patch_covers_a_fixed_share_of_the_radius() -> None:
    """Halving the image (and the points) gives the same patches: the patch scales with the path."""
    big, pts_big = scene(1.0)
    small, pts_small = scene(0.5)
    a = extract_patches(big, pts_big).astype(np.float32)
    b = extract_patches(small, pts_small).astype(np.float32)
    assert float(np.abs(a - b).mean()) < 6.0
    wider = extract_patches(big, pts_big, PatchSpec(side_mm=2.4)).astype(np.float32)
    assert float(np.abs(a - wider).mean()) > 8.0  # and the comparison has teeth


def test_rotating_the_image_rotates_nothing_in_the_patches() -> None:
    img, pts = scene()
    rot = np.ascontiguousarray(np.rot90(img))  # 90 deg counter-clockwise
    h = img.shape[0]
    w = img.shape[1]
    pts_rot = np.stack([pts[:, 1], (w - 1) - pts[:, 0]], axis=1)
    assert rot.shape[0] == w and rot.shape[1] == h
    a = extract_patches(img, pts).astype(np.float32)
    b = extract_patches(rot, pts_rot).astype(np.float32)
    assert float(np.abs(a - b).mean()) < 2.0


def test_patch_size_follows_the_spec() -> None:
    img, pts = scene()
    out = extract_patches(img, pts, PatchSpec(size=24, side_mm=2.0))
    assert out.shape == (32, 24, 24, 3)


def test_patch_side_stays_in_mm_whatever_the_radius() -> None:
    """The egg's default is unchanged (0.4 r at r = 4 mm); a skull's r = 2 mm path seen at the
    same pixels per mm gets patches just as wide in pixels, so the groove (the burr's width, not
    r's) fills the same share of them."""
    spec = PatchSpec()
    assert spec.side_mm == 1.6 and spec.side_px(440.0) == 0.4 * 440.0  # egg: bit for bit
    assert spec.side_px(220.0, 2.0) == spec.side_px(440.0, 4.0) == 176.0
    big, pts_big = scene(1.0)  # r = 4 mm at 110 px/mm
    small, pts_small = scene(0.5)  # the same ring half as wide: r = 2 mm at 110 px/mm
    egg = extract_patches(big, pts_big)
    skull = extract_patches(small, pts_small, radius_mm=2.0)
    # The bright marker sits 60 px outward in the egg's scene and 30 px in the half one: at
    # the same pixels per patch pixel it lands half as far from the centre row.
    step = 0.4 * 440 / 32
    for patches, px in ((egg, 60), (skull, 30)):
        rows = [np.unravel_index(np.argmax(g.mean(axis=2)), g.shape[:2])[0] for g in patches]
        assert np.all(np.abs(np.array(rows) - (15.5 + px / step)) <= 1)
    with pytest.raises(ValueError, match="side_mm"):
        PatchSpec(side_mm=0.0)
    with pytest.raises(ValueError, match="radius"):
        extract_patches(big, pts_big, radius_mm=-1.0)


def test_to_input_layout() -> None:
    p = np.zeros((2, 4, 4, 3), np.uint8)
    p[1, 0, 3, 2] = 255  # the red channel of one pixel
    x = to_input(p)
    assert x.shape == (2, 3, 4, 4) and x.dtype == np.float32
    assert x[1, 2, 0, 3] == pytest.approx(1.0) and x.sum() == pytest.approx(1.0)


def test_bad_input() -> None:
    img, pts = scene()
    with pytest.raises(ValueError, match="sample point 3 at"):
        bad = pts.copy()
        bad[3] = [5000, 10]
        extract_patches(img, bad)
    with pytest.raises(ValueError, match="uint8"):
        extract_patches(img.astype(np.float32), pts)
    with pytest.raises(ValueError, match="HxWx3"):
        extract_patches(img[..., 0], pts)
    with pytest.raises(ValueError, match="shape"):
        extract_patches(img, pts[:2])
    with pytest.raises(ValueError, match="non-finite"):
        bad = pts.copy()
        bad[0, 0] = np.nan
        extract_patches(img, bad)
    with pytest.raises(ValueError, match="too small"):
        extract_patches(img, np.array([[10.0, 10.0], [11.0, 10.0], [10.0, 11.0]]))


def test_points_near_the_border_still_give_patches() -> None:
    img, pts = scene()
    shifted = pts - [pts[:, 0].min() - 1, 0]  # the leftmost point one pixel from the edge
    out = extract_patches(img, shifted)
    assert out.shape == (32, 32, 32, 3)


def test_points_clear_of_tool() -> None:
    from ards.completion import points_clear_of_tool

    assert points_clear_of_tool(np.array([0.0, 0.0, 5.0])).all()  # raised over the flap centre
    on_path = points_clear_of_tool(np.array([4.0, 0.0, 0.0]))  # at point 0
    hidden = np.flatnonzero(~on_path)
    assert 0 in hidden and 16 not in hidden
    assert set(hidden) == {30, 31, 0, 1, 2}  # 2 mm reach / 0.785 mm spacing: 2 each side
    # A skull's r = 2 mm path: the 1.6 mm patches reach to 1.2 mm from the centre, clear of the
    # 1.17 mm shank over the centre (their circumscribed circles would not be).
    assert points_clear_of_tool(np.array([0.0, 0.0, 5.0]), radius_mm=2.0).all()
    off = points_clear_of_tool(np.array([0.3, 0.0, 5.0]), radius_mm=2.0)
    assert not off[0] and off[16]  # the bit 0.3 mm towards point 0 hides it, not its opposite
