"""The simulated world: one specimen (an egg or a mouse skull, by its profile), the drill on
the sim arm, the contact force, stepped in time.

``World(scenario, seed, config=WorldConfig)`` (a profile: ``sim_devices.profiles.load``)
builds the specimen and its pre-drilled state from a scenario name (see
scenarios.py); ``step(dt)`` advances the physics on the world's own clock (``world.clock``), in
sub-steps of 1/physics_hz (100 Hz: the burr moves ~10 um per step at a 1 mm/s feed). The world
exposes device-boundary objects only:

* ``world.arm``: the sim arm; ``world.attach_bus(bus)`` puts it on ARM_COMMAND / ARM_STATE;
* ``world.force_input_n(t)``: the vertical force on the load cell at time t (contact force plus
  cutting ripple and knocks), which drives the load-cell model and its output stage (where the
  stuck, rail, drift and gain faults act) -> ADS1115 or CAN node (``world.ads1115()``,
  ``world.can_node(...)``);
* ``world.stereo_camera()`` and ``world.overview_camera()``: camera sources.

Its state goes out as frozen data, ``world.state()`` (a ``sim_devices.state.WorldState``):
the cameras render it, the render mirror sends it to another process (where ``show(state)``
puts it into a mirror world), and the scorer reads ground truth from it. Nothing outside this
module touches the world's fields. Ground truth (remaining bone, membrane damage,
detachability) is read only through ``sim_devices.scoring.scorer``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from ards.lcm_bus import Bus

from sim_devices.devices.ads1115 import Ads1115Emulator
from sim_devices.devices.arm import SimArm
from sim_devices.devices.can_node import CanSensorNode
from sim_devices.devices.force_chain import ForeignSampler, make_ads1115, make_can_node
from sim_devices.params import WorldConfig
from sim_devices.physics.drilling import REGION_NONE, ContactResult, DrillContact
from sim_devices.physics.egg import EggGeometry
from sim_devices.physics.flap import FlapModel
from sim_devices.physics.groove import Groove
from sim_devices.rendering.cameras import OverviewCameraSource, StereoCameraSource
from sim_devices.scenarios.catalog import Scenario, build_scenario
from sim_devices.scenarios.faults import FaultSchedule, FaultSpec
from sim_devices.state import GrooveState, Pose, Truth, WorldEvent, WorldState, frozen_copy

MAX_EVENTS = 500  # a long trial's fracture events are merged past this
ARM_FAULTS = ("arm_fault", "arm_state_frozen")  # faults the world applies to the sim arm


class World:
    def __init__(
        self,
        scenario: str | Scenario = "fresh",
        seed: int = 0,
        *,
        config: WorldConfig | None = None,
        bus: Any = None,
        start_time: float = 0.0,
    ) -> None:
        """``start_time``: the clock's value at t = 0 (``time.monotonic()`` in real time)."""
        self.config = config or WorldConfig()
        self.scenario = (
            scenario
            if isinstance(scenario, Scenario)
            else build_scenario(scenario, seed, self.config)
        )
        self.seed = seed
        self.t = start_time
        self._t0 = start_time
        self._steps = 0  # time is t0 + steps * dt, so it does not drift by summation
        self._dt = 1.0 / self.config.physics_hz
        self._target = start_time  # time asked for; physics runs in whole steps up to it
        self._rng = np.random.default_rng([seed, 0x3D])
        p = self.scenario.egg
        self._geo = EggGeometry(
            p, self.config.eggs, path_radius_mm=self.config.specimen.path_radius_mm
        )
        self._groove = Groove(self._geo)
        self.scenario.apply_groove(self._groove, self.config.drill.burr_radius_mm)
        self._flap = FlapModel.of(self._groove, self.config.flap, p)
        self._contact = DrillContact(self._geo, self._groove, self._flap, p, self.config.drill)
        self._truth = Truth()  # replaced as it changes; the events kept apart
        self._events: list[WorldEvent] = []
        self._q = np.zeros(3)  # flap displacement now (for cameras)
        self._p = np.zeros(3)  # the surround's displacement now (for cameras)
        self._last = ContactResult()
        self._f_prev = (0.0, 0.0)  # (t, force) at the previous physics step
        self._f_now = (0.0, 0.0)
        self.faults = FaultSchedule(list(self.scenario.faults))
        self.fault_listeners: list[Any] = []  # devices that act on faults themselves
        self.arm = SimArm(self.config.arm, clock=self.clock, seed=seed)
        self._arm_fault_applied: set[int] = set()
        self._arm_fault_done: set[int] = set()
        self.foreign_sampler: Any = None  # the second_sampler fault's publisher, once on a bus
        self._foreign_with_physics = True
        # Called after every physics step with (t, true contact force): for benchmarks that
        # measure what a fault did (the fault matrix); the rig never reads them.
        self.step_observers: list[Any] = []
        self._groove_state: GrooveState | None = None  # cached per groove version
        self._shown: WorldState | None = None  # a mirror's state, until the next step
        if bus is not None:
            self.attach_bus(bus)

    # --- time -----------------------------------------------------------------------------
    def clock(self) -> float:
        return self.t

    @property
    def steps(self) -> int:
        """Physics steps taken (the clock is start_time + steps / physics_hz)."""
        return self._steps

    def attach_bus(
        self,
        bus: Any,
        arrival_clock: Callable[[], float] | None = None,
        *,
        foreign_with_physics: bool = True,
    ) -> None:
        """Put the arm (and the second_sampler fault's publisher) on ``bus``; ``arrival_clock``:
        see SimArm.attach. A runtime that steps its force chain itself after the physics
        (lockstep) passes ``foreign_with_physics=False`` and steps ``foreign_sampler`` with its
        own sampler, so a foreign sample is never delivered before the runtime's clock reaches
        its time."""
        self.arm.attach(bus, arrival_clock)  # (see SimArm.attach)
        self.foreign_sampler = ForeignSampler(self, bus)
        self._foreign_with_physics = foreign_with_physics

    def make_bus(self, url: str = "memq://", suffix: str = "", auth: Any = None) -> Any:
        """A Bus on the world's clock (memq:// for lockstep) with the arm attached; ``auth``:
        the rig's key (ards.auth.Authenticator; memq:// makes an ephemeral one)."""
        bus = Bus(url, suffix, clock=self.clock, auth=auth)
        self.attach_bus(bus)
        return bus

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds in physics sub-steps (a remainder carries to the next call)."""
        self._target = max(self._target, self.t) + dt
        self.run_until(self._target)

    def run_until(self, t_end: float) -> None:
        """Take every physics sub-step that ends by ``t_end`` (to within 1e-6 of a step, so a
        caller's summed clock that drifts by rounding never loses a step)."""
        self._target = max(self._target, t_end)
        n = math.floor((t_end - self._t0) / self._dt + 1e-6)
        while self._steps < n:
            self._substep(self._dt)

    def inject(self, fault: FaultSpec | str, **kwargs: Any) -> FaultSpec:
        """Schedule a fault by name (see faults.py); starts now unless ``start_s`` is given."""
        spec = fault if isinstance(fault, FaultSpec) else FaultSpec(fault, **kwargs)
        if spec.start_s is None:
            spec = FaultSpec(spec.name, self.t, spec.duration_s, spec.magnitude)
        self.faults.add(spec)
        for listener in self.fault_listeners:
            listener(spec)
        return spec

    # --- physics --------------------------------------------------------------------------
    def _substep(self, h: float) -> None:
        self._shown = None
        self._steps += 1
        self.t = self._t0 + self._steps * h
        for idx, spec in enumerate(self.faults.specs):
            if spec.name not in ARM_FAULTS or idx in self._arm_fault_done:
                continue
            if spec.active(self.t) and idx not in self._arm_fault_applied:
                self._arm_fault_applied.add(idx)
                if spec.name == "arm_fault":
                    self.arm.set_fault(message=f"drive fault (injected at {spec.start_s:.3f} s)")
                else:
                    self.arm.freeze_state()
            elif idx in self._arm_fault_applied and not spec.active(self.t):
                self._arm_fault_done.add(idx)
                if spec.name == "arm_fault":
                    self.arm.clear_fault()
                else:
                    self.arm.thaw_state()
        self.arm.advance(h)
        if self.foreign_sampler is not None and self._foreign_with_physics:
            self.foreign_sampler.step(self.t)
        res = self._contact.step(self.arm.tip(), self.arm.spindle, h)
        if res.cutting:
            res.force_n *= self._slope_drag_factor()
        self._last = res
        self._f_prev = self._f_now
        self._f_now = (self.t, res.force_n)
        if self.step_observers:
            for observe in self.step_observers:
                observe(self.t, res.force_n)
        if res.region == REGION_NONE:
            self._q = self._flap.q_set.copy()
            self._p = np.zeros(3)
            return
        if res.force_n > self._truth.max_force_n:
            self._note(max_force_n=res.force_n)
        if res.force_n > self.config.drill.overload_n and not self._truth.crushed:
            self._note(crushed=True)
            self._events.append(
                WorldEvent(self.t, "overload", f"{res.force_n:.2f} N crushed the shell")
            )
        if res.flap_load_n > 1e-4:
            q, failures, force = self._flap.load(
                res.force_n,
                res.flap_x,
                res.flap_y,
                phi=res.flap_share,
                c_other=res.series_mm_n,
            )
            if failures:
                res.force_n = force
                self._f_now = (self.t, force)
                self._note(palpation_failures=self._truth.palpation_failures + failures)
                if len(self._events) < MAX_EVENTS:
                    self._events.append(
                        WorldEvent(
                            self.t, "fracture", f"{failures} ligament bins failed under load"
                        )
                    )
                else:
                    self._note(events_dropped=self._truth.events_dropped + 1)
            self._q = q
            self._p = self._flap.surround_displacement(q)
            edge = abs(q[0]) + math.hypot(q[1], q[2]) * self._flap.radius
            if edge > self.config.flap.membrane_tear_mm and not self._truth.membrane_torn:
                self._note(membrane_torn=True)
                self._events.append(
                    WorldEvent(self.t, "membrane_tear", f"flap edge at {edge:.2f} mm")
                )
        else:
            self._q = self._flap.q_set.copy()
            self._p = np.zeros(3)
        if res.cutting:
            self._maybe_crack(res)

    def _slope_drag_factor(self) -> float:
        """Feeding along a slope, the burr's drag along the surface has a vertical part: less
        pressing uphill, more downhill (friction coefficient ``slope_friction``)."""
        vx, vy = self.arm.vel[0], self.arm.vel[1]
        speed = math.hypot(vx, vy)
        if speed < 1e-3:
            return 1.0
        x, y, _ = self.arm.tip()
        gx, gy = self._geo.surface_gradient(x, y)
        return 1.0 - self.config.drill.slope_friction * (gx * vx + gy * vy) / speed

    def _maybe_crack(self, res: ContactResult) -> None:
        flaw = self.scenario.egg.flaw
        if flaw is None or self._truth.cracked or res.force_n < flaw.force_n:
            return
        if float(self._groove.completion().mean()) < flaw.completion:
            return
        self._crack(flaw.angle_rad, flaw.arc_rad, flaw.drop_mm)

    def _crack(self, angle: float, arc: float, drop: float) -> None:
        """A crack runs along the groove: ligaments over ``arc`` break, the flap sets by ``drop``
        on that side (pivoting about the opposite edge)."""
        self._groove.fracture(self._groove.bins_near(angle, arc / 2))
        a = self._flap.radius
        self._flap.q_set = self._flap.q_set + np.array(
            [drop / 2, drop / (2 * a) * math.cos(angle), drop / (2 * a) * math.sin(angle)]
        )
        self._note(cracked=True)
        self._events.append(
            WorldEvent(
                self.t,
                "crack",
                f"crack at {math.degrees(angle):.0f} deg over {math.degrees(arc):.0f} deg, "
                f"flap set {drop:.2f} mm",
            )
        )

    # --- device boundary: force -----------------------------------------------------------
    def contact_force_n(self, t: float | None = None) -> float:
        """Vertical contact force at time t (interpolated between physics steps), + pressing."""
        t = self.t if t is None else t
        (t0, f0), (t1, f1) = self._f_prev, self._f_now
        if t >= t1 or t1 <= t0:
            f = f1
        elif t <= t0:
            f = f0
        else:
            f = f0 + (f1 - f0) * (t - t0) / (t1 - t0)
        if f > 0 and self._last.cutting and self.arm.spindle > 0.1:
            f *= 1.0 + self.config.drill.chatter_fraction * float(self._rng.standard_normal())
        return f

    def force_input_n(self, t: float | None = None) -> float:
        """The force the load cell sees at t: contact force with the knocks (force_spike) added.
        The faults of the sensor's output stage act after the load cell (devices.SensorOutput)."""
        t = self.t if t is None else t
        f = self.contact_force_n(t)
        for spec in self.faults.active_specs("force_spike", t):
            f += spec.magnitude if spec.magnitude is not None else 1.5
        return f

    def sensor_dropout(self, t: float | None = None) -> bool:
        """True while the force sensor is not answering (the sensor_dropout fault)."""
        return self.faults.active("sensor_dropout", self.t if t is None else t)

    def ads1115(self, **kwargs: Any) -> Ads1115Emulator:
        """An SMBus-like ADS1115 emulator reading the load cell under this egg (see
        devices/force_chain.py)."""
        return make_ads1115(self, **kwargs)

    def can_node(self, bus: Any, **kwargs: Any) -> CanSensorNode:
        """The CAN sensor node under this egg, sending on the python-can ``bus``."""
        return make_can_node(self, bus, **kwargs)

    # --- device boundary: cameras ---------------------------------------------------------
    def stereo_camera(self, **kwargs: Any) -> StereoCameraSource:
        return StereoCameraSource(self, **kwargs)

    def overview_camera(self, **kwargs: Any) -> OverviewCameraSource:
        return OverviewCameraSource(self, **kwargs)

    # --- the seam: the world's state as frozen data -----------------------------------------
    def state(self) -> WorldState:
        """What the world holds now (see sim_devices.state); a shown state until the next step."""
        if self._shown is not None:
            return self._shown
        g = self._groove
        key = (g.version, g.structure_version)
        gs = self._groove_state
        if gs is None or (gs.version, gs.structure_version) != key:
            gs = self._groove_state = GrooveState.of(g)
        return WorldState(
            pose=Pose(
                t=self.t,
                tip_mm=self.arm.tip(),
                flap_q=frozen_copy(self._q),
                contact_force_n=self._f_now[1],
                clamp_shift_mm=self._f_now[1] / self.scenario.egg.clamp_n_mm,
                surround_q=frozen_copy(self._p),
            ),
            groove=gs,
            geometry=self._geo,
            truth=replace(
                self._truth,
                events=tuple(self._events),
                off_path_cut_s=self._contact.off_path_cut_s,
            ),
        )

    def _note(self, **changes: Any) -> None:
        """Ground truth changed (a crack, the peak force, ...)."""
        self._truth = replace(self._truth, **changes)

    def show(self, state: WorldState) -> None:
        """Report ``state`` (another world's, sent by the render mirror) until the next step:
        a mirror world's cameras render it. Its clock goes to the state's time."""
        self._shown = state
        self.t = state.pose.t
