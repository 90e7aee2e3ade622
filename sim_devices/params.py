"""Constants and ranges of the simulated world, as TOML-loadable dataclasses.

One place for every number the physics uses; sim_devices/README.md explains the laws they enter.
Load overrides with ``ards.config.load_toml(WorldConfig, path)``; every field has a default.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ards.arm_motion import ArmConfig

# Angular resolution of the groove state: 1024 bins on the r = 4 mm path are 24.5 um apart,
# twenty per 0.5 mm burr diameter.
RING_BINS = 1024


@dataclass
class EggPopulation:
    """Ranges that seeded specimens are drawn from (uniform unless stated). The name is the
    egg's, the fields serve either specimen (sim_devices/profiles/*.toml give their values):
    "membrane" is what lies under the bone (the egg's shell membrane, the skull's dura)."""

    thickness_mean_mm: tuple[float, float] = (0.32, 0.38)
    thickness_min_mm: float = 0.30  # thickness around the path stays in [min, max]
    thickness_max_mm: float = 0.40
    # Harmonics k = 1..n of the thickness around the path, amplitude drawn from this / k.
    thickness_harmonics: int = field(default=4, metadata={"min": 0})
    thickness_harmonic_mm: tuple[float, float] = (0.005, 0.025)
    # A suture (a bone ridge along a straight line through the window region): with this
    # probability a specimen has one, at a random direction and offset from the centre; where it
    # crosses the path the bone is thicker by suture_ridge_mm over suture_width_mm. 0: none.
    suture_probability: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})
    suture_ridge_mm: tuple[float, float] = (0.0, 0.0)
    suture_width_mm: tuple[float, float] = (0.3, 0.3)
    suture_offset_mm: tuple[float, float] = (0.0, 0.0)  # |offset| of the line from the centre
    curvature_radius_minor_mm: tuple[float, float] = (19.0, 24.0)  # across the egg
    curvature_radius_major_mm: tuple[float, float] = (26.0, 34.0)  # along the egg
    tilt_deg: tuple[float, float] = (0.5, 3.0)  # slope of the surface at the circle's centre
    surface_offset_sd_mm: float = 0.03  # true surface at the origin vs the task-frame estimate
    membrane_heave_n_mm: tuple[float, float] = (1.2, 2.4)  # free flap on membrane, heave
    membrane_tilt_ratio: tuple[float, float] = (1.0, 1.5)  # tilt vs a Winkler foundation
    # Bending of the bone around the window under a press, in series with the flap's bridges
    # (heave N/mm; tilt in the same ratio as the membrane's). (0, 0): rigid (the egg's shell at
    # these forces: an attached flap deflects < 1 um).
    surround_n_mm: tuple[float, float] = (0.0, 0.0)
    # How far past the path that bending reaches: the bone's deflection falls smoothly from the
    # rim's (the surround's displacement) to none this far out (the cameras draw it).
    surround_reach_mm: float = field(default=2.0, metadata={"min": 0.1})
    clamp_n_mm: tuple[float, float] = (30.0, 80.0)  # egg + clamp + load cell in series
    cut_coeff_scale: tuple[float, float] = (0.8, 1.25)  # egg-to-egg hardness of the bone
    breakthrough_mm: tuple[float, float] = (0.025, 0.040)
    # Effective strength of the shell with its fused membrane fibres (calcite alone: 30-50 MPa),
    # set so drilling thrust (~1 N) rarely frees a flap before most of the path is through, a
    # 0.4 N press does not break near-complete bridges, and a 1 mm x 0.2 mm bridge hinges under
    # a press opposite it instead of snapping.
    strength_mpa: tuple[float, float] = (200.0, 300.0)
    flaw_probability: float = field(default=0.08, metadata={"min": 0.0, "max": 1.0})
    flaw_force_n: tuple[float, float] = (0.15, 0.40)  # thrust that opens a latent flaw
    flaw_completion: tuple[float, float] = (0.5, 0.8)  # ... once the groove is this deep
    crack_drop_mm: tuple[float, float] = (0.20, 0.50)  # set of the flap edge on the crack side
    crack_arc_deg: tuple[float, float] = (40.0, 120.0)  # arc of ligaments the crack breaks


@dataclass
class DrillConfig:
    burr_radius_mm: float = field(default=0.25, metadata={"min": 0.05})
    # Preston-type removal: bone volume per second = cut_coeff * thrust (spindle at speed).
    cut_coeff_mm3_per_ns: float = field(default=0.012, metadata={"min": 0.0})
    # Thin residual bone under the burr bends away: k_floor = floor_kappa * h^3 (h in mm).
    floor_kappa_n_per_mm4: float = 160_000.0
    floor_k_max_n_mm: float = 2000.0
    shell_k_n_mm: float = 300.0  # outer shell around the groove, locally
    spindle_spinup_s: float = 0.2
    chatter_fraction: float = 0.08  # sd of the vertical cutting-force ripple / thrust
    slope_friction: float = 0.3  # friction coefficient coupling feed drag into Fz on slopes
    overload_n: float = 4.0  # contact force that crushes the shell


@dataclass
class FlapConfig:
    young_mpa: float = 30_000.0  # eggshell calcite (published 15-35 GPa)
    ligament_length_mm: float = 0.5  # groove width a bridge spans
    # The flap's edge pushed this far into the specimen damages what is beneath (the egg's
    # membrane tears; the skull's brain is compressed).
    membrane_tear_mm: float = 1.0
    # The burr deeper than this past the inner surface damages the membrane (egg) or dura (skull).
    membrane_tolerance_mm: float = 0.05
    tweezer_force_n: float = 2.5  # load of forcible removal (scorer)


@dataclass
class CameraConfig:
    stereo_noise_sd: float = 2.0  # grey levels
    overview_noise_sd: float = 2.0
    lighting_drift_sd: float = 0.01  # random walk of the lighting gain per frame
    lighting_range: tuple[float, float] = (0.94, 1.06)


@dataclass
class SpecimenConfig:
    """Which specimen the world holds (its profile's name), the window drilled in it and how the
    cameras see it. The profile's TOML sets the rest (population, drill, flap) beside it."""

    name: str = field(default="egg", metadata={"choices": ("egg", "mouse-skull")})
    path_radius_mm: float = field(default=4.0, metadata={"min": 0.5})  # the drilling circle
    look: str = field(default="eggshell", metadata={"choices": ("eggshell", "bone")})


@dataclass
class WorldConfig:
    physics_hz: float = field(default=100.0, metadata={"min": 10.0})
    specimen: SpecimenConfig = field(default_factory=SpecimenConfig)
    eggs: EggPopulation = field(default_factory=EggPopulation)
    drill: DrillConfig = field(default_factory=DrillConfig)
    flap: FlapConfig = field(default_factory=FlapConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
