"""Snapshots keep a mirror world (the lockstep vision process's, the rig's camera process's) on
the world it mirrors: the cameras render the same images from both."""

from __future__ import annotations

import numpy as np

from sim_devices.params import RING_BINS
from sim_devices.rendering.render_mirror import Snapshots, apply
from sim_devices.scoring import scorer
from sim_devices.scripted import Driver
from sim_devices.world import World


def _same_groove(a: World, b: World) -> bool:
    ga, gb = a.state().groove, b.state().groove
    return (
        np.array_equal(ga.depth, gb.depth)
        and np.array_equal(ga.floor, gb.floor)
        and np.array_equal(ga.fractured, gb.fractured)
        and (ga.version, ga.structure_version) == (gb.version, gb.structure_version)
    )


def test_row_snapshots_carry_only_the_changed_rows_and_keep_the_mirror_exact():
    world, mirror = World("fresh", 3), World("fresh", 3)
    snaps = Snapshots(rows_only=True)
    first = snaps.take(world)
    assert first.groove is not None  # the first one is whole
    apply(mirror, first)

    drv = Driver(world)
    zs = scorer.surface_z(world, 4.0, 0.0)
    drv.move_to((4.0, 0.0, zs + 0.2), spindle=True)
    drv.move_to((4.0, 0.0, zs - 0.1), speed=0.1, spindle=True)  # a plunge: one spot cut
    plunge = snaps.take(world)
    assert plunge.groove is None and plunge.groove_rows is not None
    rows = plunge.groove_rows.rows
    assert 0 < len(rows) < RING_BINS // 10
    apply(mirror, plunge)
    assert _same_groove(world, mirror)

    for angle in np.linspace(0.0, np.pi / 2, 6)[1:]:  # a quarter of the path, in steps
        x, y = 4.0 * np.cos(angle), 4.0 * np.sin(angle)
        drv.move_to((x, y, scorer.surface_z(world, x, y) - 0.1), speed=1.0, spindle=True)
        apply(mirror, snaps.take(world))
    assert _same_groove(world, mirror)
    drv.move_to((x, y, scorer.surface_z(world, x, y) + 0.5), speed=2.0)
    apply(mirror, snaps.take(world))
    world.step(0.5)
    unchanged = snaps.take(world)
    assert unchanged.groove is None and unchanged.groove_rows is None
    apply(mirror, unchanged)

    a, b = world.stereo_camera().read(), mirror.stereo_camera().read()
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)


def test_whole_snapshots_need_not_all_be_applied():
    """The rig's camera process drops stale snapshots: without rows_only each changed groove
    goes whole, so the newest snapshot alone brings the mirror up to date."""
    world, mirror = World("fresh", 4), World("fresh", 4)
    snaps = Snapshots()
    snaps.take(world)  # never applied
    drv = Driver(world)
    zs = scorer.surface_z(world, 4.0, 0.0)
    drv.move_to((4.0, 0.0, zs - 0.1), speed=0.5, spindle=True)
    latest = snaps.take(world)
    assert latest.groove is not None and latest.groove_rows is None
    apply(mirror, latest)
    assert _same_groove(world, mirror)
