"""Labelled overview frames of random eggs in random completion states (the dataset source).

``labelled_frames`` yields frames with their ground truth at the sample points;
``ards.completion.dataset.write_dataset`` writes them as a dataset (``ards completion dataset``),
with ``dataset_info`` saying how they were made.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from ards.completion.calibration import OverviewCalibration, sample_points_px
from ards.completion.ring import periodic_interp
from ards.drill_path import RADIUS_MM as PATH_RADIUS_MM
from ards.drill_path import sample_angles

from sim_devices.rendering.completion_states import random_state, random_thickness
from sim_devices.rendering.overview_renderer import OverviewRenderer


@dataclass
class LabelledFrame:
    """A rendered frame with its ground truth at the sample points (for datasets and tests)."""

    image: np.ndarray
    calib: OverviewCalibration
    points_px: np.ndarray  # (32, 2): as annotated (the calibration's points plus any jitter)
    levels: np.ndarray  # (32,): true completion at the sample points
    egg_seed: int
    frame_index: int
    kind: str
    drill_tip_mm: np.ndarray | None = None  # where the drill was drawn, if in view

    @property
    def pixels_per_mm(self) -> float:
        return self.calib.pixels_per_mm()

    @property
    def meta(self) -> dict[str, Any]:
        """What a dataset keeps of the frame's making (``ards.completion.dataset`` meta)."""
        meta: dict[str, Any] = {"egg_seed": self.egg_seed, "frame": self.frame_index}
        meta["kind"] = self.kind
        if self.drill_tip_mm is not None:
            meta["drill_tip_mm"] = np.round(self.drill_tip_mm, 3).tolist()
        return meta


def egg_seed_for(dataset_seed: int, egg_index: int) -> int:
    """Egg seeds of a dataset: disjoint between dataset seeds (up to 100000 eggs each)."""
    return int(dataset_seed) * 100_000 + int(egg_index)


def labelled_frames(
    seed: int,
    count: int,
    images_per_egg: int = 2,
    point_jitter_mm: float = 0.0,
    drill_fraction: float = 0.25,
    *,
    look: str = "eggshell",
    path_radius_mm: float = PATH_RADIUS_MM,
) -> Iterator[LabelledFrame]:
    """``count`` frames of random eggs in random completion states, ``images_per_egg`` per egg;
    ``look`` and ``path_radius_mm``: another specimen (``OverviewRenderer.for_specimen``:
    "bone" and 2.0 for mouse skulls).

    In ``drill_fraction`` of them the drill is in view, raised over the flap (within 1.5 mm of
    the centre, 1 to 15 mm up) as it is while the overview is rated: its shank stays clear of
    the sample points' patches, but its shadow may fall across the path."""
    renderer: OverviewRenderer | None = None
    thickness = np.zeros(1)
    for i in range(count):
        egg_index, frame_index = divmod(i, images_per_egg)
        egg = egg_seed_for(seed, egg_index)
        if renderer is None or frame_index == 0:
            renderer = OverviewRenderer.for_specimen(egg, path_radius_mm=path_radius_mm, look=look)
            thickness = random_thickness(np.random.default_rng([egg, 0x7C]))
        rng = np.random.default_rng([egg, frame_index, 0x57A7E])
        comp, kind = random_state(rng)
        tip = None
        if rng.random() < drill_fraction:
            # Over the flap: within 1.5 mm of the centre on the egg's r = 4 mm path.
            reach = 1.5 * path_radius_mm / PATH_RADIUS_MM
            a, r = rng.uniform(0, 2 * math.pi), reach * math.sqrt(rng.random())
            tip = np.array([r * math.cos(a), r * math.sin(a), rng.uniform(1.0, 15.0)])
        image = renderer.render(comp, thickness, drill_tip_mm=tip, frame_seed=frame_index)
        angles = sample_angles(renderer.calib.num_points)
        levels = periodic_interp(comp, angles).astype(np.float64)
        pts = sample_points_px(renderer.calib)
        if point_jitter_mm > 0:
            pts = pts + rng.normal(0, point_jitter_mm * renderer.calib.pixels_per_mm(), pts.shape)
        yield LabelledFrame(image, renderer.calib, pts, levels, egg, frame_index, kind, tip)


def dataset_info(
    seed: int,
    images: int,
    images_per_egg: int = 2,
    point_jitter_mm: float = 0.0,
    *,
    look: str = "eggshell",
    path_radius_mm: float = PATH_RADIUS_MM,
) -> dict[str, object]:
    """How ``labelled_frames(seed, images, images_per_egg, point_jitter_mm, look=...,
    path_radius_mm=...)`` was made, for dataset.json (an egg's keeps today's keys)."""
    specimen: dict[str, object] = {}
    if look != "eggshell" or path_radius_mm != PATH_RADIUS_MM:
        specimen = {"look": look, "path_radius_mm": path_radius_mm}
    return {
        **specimen,
        "generator": "sim_devices.rendering.labelled_frames",
        "seed": seed,
        "images": images,
        "images_per_egg": images_per_egg,
        "egg_seeds": [egg_seed_for(seed, 0), egg_seed_for(seed, (images - 1) // images_per_egg)],
        "point_jitter_mm": point_jitter_mm,
    }
