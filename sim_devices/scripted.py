"""Scripted arm motions for physics tests and benchmarks (a stand-in for the supervisor).

They command the sim arm exactly as the supervisor would (arm_command_t through the arm's
command handler, so latency and limits apply) and read the world's ground truth to record what
happened; they are test and bench tools, never part of the rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ards.drill_path import sample_points

from sim_devices.devices.arm import MODE_MOVE_TO, MODE_STOP, MODE_VELOCITY, make_command
from sim_devices.world import World


class Driver:
    def __init__(self, world: World) -> None:
        self.world = world
        self.seq = 0

    def send(self, mode: int, **kw: object) -> None:
        self.seq += 1
        self.world.arm.on_command(make_command(mode, seq=self.seq, **kw))  # type: ignore[arg-type]

    def move_to(
        self, target: tuple[float, float, float], speed: float = 5.0, spindle: bool = False
    ) -> None:
        self.send(MODE_MOVE_TO, target=target, max_speed=speed, spindle=spindle)
        w = self.world
        for _ in range(100_000):
            w.step(0.01)
            if not w.arm.moving and w.arm.seq_ack == self.seq:
                return
        raise RuntimeError(f"arm did not reach {target}")


@dataclass
class PressTrace:
    t: list[float] = field(default_factory=list)
    tip_z: list[float] = field(default_factory=list)
    force_n: list[float] = field(default_factory=list)
    flap_mm: list[float] = field(default_factory=list)  # mean flap deflection vs the shell

    def deflection_at_force(self, limit_n: float) -> float:
        """Mean flap deflection when the force first reached ``limit_n`` (or at the end)."""
        f = np.asarray(self.force_n)
        hit = np.flatnonzero(f >= limit_n)
        i = int(hit[0]) if hit.size else len(f) - 1
        return float(self.flap_mm[i])

    def force_at_deflection(self, d_mm: float) -> float:
        """Force when the mean deflection first exceeded ``d_mm`` (inf if it never did)."""
        d = np.asarray(self.flap_mm)
        hit = np.flatnonzero(d > d_mm)
        return float(self.force_n[int(hit[0])]) if hit.size else math.inf


def press(
    world: World,
    x: float,
    y: float,
    *,
    speed_mm_s: float = 0.05,
    force_limit_n: float = 0.40,
    max_travel_mm: float = 1.5,
    dt: float = 0.01,
) -> PressTrace:
    """Palpate: hover 0.2 mm above (x, y), descend at ``speed_mm_s`` until ``force_limit_n``."""
    drv = Driver(world)
    zs = world.state().geometry.surface_z_scalar(x, y)
    drv.move_to((x, y, zs + 0.2))
    drv.send(MODE_VELOCITY, velocity=(0.0, 0.0, -speed_mm_s), max_speed=speed_mm_s)
    trace = PressTrace()
    z0 = world.arm.tip()[2]
    refresh = 0.0
    while True:
        world.step(dt)
        refresh += dt
        if refresh >= 0.1:  # keep the velocity command alive, as a supervisor would
            refresh = 0.0
            drv.send(MODE_VELOCITY, velocity=(0.0, 0.0, -speed_mm_s), max_speed=speed_mm_s)
        f = world.contact_force_n()
        trace.t.append(world.t)
        trace.tip_z.append(world.arm.tip()[2])
        trace.force_n.append(f)
        trace.flap_mm.append(float(world.state().pose.flap_q[0]))
        if f >= force_limit_n or z0 - world.arm.tip()[2] > max_travel_mm:
            break
    drv.send(MODE_STOP)
    world.step(0.1)
    return trace


def circle_path(z_of_angle: np.ndarray, radius: float) -> np.ndarray:
    """(N, 3) points on the drilling circle of ``radius`` (the world's
    ``config.specimen.path_radius_mm``) at the given z per point (ards.drill_path's)."""
    return np.column_stack([sample_points(radius, len(z_of_angle)), z_of_angle])


def path_below_surface(world: World, depth_of_thickness: Any, n: int = 64) -> np.ndarray:
    """A circle on the world's path whose z is the true surface minus ``depth_of_thickness(t)``
    (t: the bone's thickness) at each of ``n`` points."""
    r = world.config.specimen.path_radius_mm
    a = np.arange(n) * 2 * math.pi / n
    state = world.state()
    zs = state.geometry.surface_z(r * np.cos(a), r * np.sin(a))
    t = np.interp(a, state.geometry.bin_angles, state.groove.thickness, period=2 * math.pi)
    return circle_path(zs - depth_of_thickness(t), r)


def drill_pass(
    world: World,
    path: np.ndarray,
    *,
    feed_mm_s: float = 1.0,
    dt: float = 0.01,
    stream_hz: float = 100.0,
    plunge_mm_s: float = 0.1,
) -> dict[str, float]:
    """One closed pass along ``path`` (N x 3), streaming MOVE_TO set-points at the feed speed."""
    drv = Driver(world)
    p0 = path[0]
    above = world.state().geometry.surface_z_scalar(float(p0[0]), float(p0[1])) + 0.3
    drv.move_to((p0[0], p0[1], above), speed=5.0, spindle=True)
    drv.move_to(tuple(p0), speed=plunge_mm_s, spindle=True)  # type: ignore[arg-type]
    closed = np.vstack([path, path[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s[-1])
    t_total = length / feed_mm_s
    t = 0.0
    step = 1.0 / stream_hz
    forces: list[float] = []
    next_cmd = 0.0
    while t < t_total + 0.2:
        if t >= next_cmd:
            si = min(t * feed_mm_s, length)
            tgt = [float(np.interp(si, s, closed[:, k])) for k in range(3)]
            drv.send(MODE_MOVE_TO, target=tuple(tgt), max_speed=feed_mm_s * 1.5, spindle=True)
            next_cmd += step
        world.step(dt)
        t += dt
        forces.append(world.contact_force_n())
    drv.move_to((p0[0], p0[1], p0[2] + 0.5), speed=2.0, spindle=False)
    f = np.asarray(forces)
    return {"mean_force_n": float(f.mean()), "max_force_n": float(f.max()), "time_s": t}
