"""What the simulated rig process adds for ``ards up --sim``: cameras into shared memory, the
calibration files a rig would have (MSCS YAML, overview camera model, the load cell's
calibration for the sampler), and the ground-truth score written when it ends (for the report).

The cameras render in a process of their own (``sim_devices.rendering.render_mirror``), so
rendering never delays the physics, the arm or the CAN node of the world process.
"""

from __future__ import annotations

import json
from pathlib import Path

from sim_devices.devices.force_chain import make_loadcell
from sim_devices.rig.render_process import RenderProcess
from sim_devices.scoring.scorer import score
from sim_devices.world import World


class SimRigExtras:
    def __init__(
        self,
        world: World,
        *,
        stereo_shm: str | None = None,
        overview_shm: str | None = None,
        overview_hz: float = 1.0,
        files_dir: str | None = None,
        score_out: str | None = None,
    ) -> None:
        self.world = world
        self.score_out = score_out
        self.renderer: RenderProcess | None = None
        if files_dir:
            self.write_files(Path(files_dir))
        if stereo_shm or overview_shm:
            # 4K renders are costly; the supervisor needs one per drilling cycle, not 30 Hz.
            self.renderer = RenderProcess(
                world, stereo_shm=stereo_shm, overview_shm=overview_shm, overview_hz=overview_hz
            )

    def write_files(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.world.stereo_camera().write_calibration(out / "mscs.yaml")
        self.world.overview_camera().write_calibration(out / "overview.json")
        cell = make_loadcell(self.world)
        # The load cell's calibration certificate, as the sampler's config on a real rig.
        (out / "sampler.toml").write_text(
            f"sensitivity = {cell.sensitivity_v_per_n!r}\noffset = {cell.offset_v!r}\n"
        )

    def pump(self) -> None:
        if self.renderer is not None:
            self.renderer.pump()

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
        if self.score_out:
            Path(self.score_out).write_text(json.dumps(score(self.world).to_dict(), indent=2))
