"""What the simulated rig process adds for ``ards up --sim``: cameras into shared memory, the
calibration files a rig would have (MSCS YAML, overview camera model, the load cell's
calibration for the sampler), and the ground-truth score written when it ends (for the report).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path
from typing import Any

from ards.rig.camera_pump import CameraPump


class SimRigExtras:
    def __init__(
        self,
        world: Any,
        *,
        stereo_shm: str | None = None,
        overview_shm: str | None = None,
        overview_hz: float = 1.0,
        files_dir: str | None = None,
        score_out: str | None = None,
    ) -> None:
        self.world = world
        self.score_out = score_out
        self.pumps: list[CameraPump] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if stereo_shm:
            self.pumps.append(CameraPump(world.stereo_camera(fps=20.0), stereo_shm, stereo=True))
        if overview_shm:
            # 4K renders are costly; the supervisor needs one per drilling cycle, not 30 Hz.
            self.pumps.append(
                CameraPump(world.overview_camera(fps=overview_hz), overview_shm, stereo=False)
            )
        if files_dir:
            self.write_files(Path(files_dir))

    def write_files(self, out: Path) -> None:
        from sim_devices.devices import make_loadcell

        out.mkdir(parents=True, exist_ok=True)
        self.world.stereo_camera().write_calibration(out / "mscs.yaml")
        self.world.overview_camera().write_calibration(out / "overview.json")
        cell = make_loadcell(self.world)
        # The load cell's calibration certificate, as the sampler's config on a real rig.
        (out / "sampler.toml").write_text(
            f"sensitivity = {cell.sensitivity_v_per_n!r}\noffset = {cell.offset_v!r}\n"
        )

    def start(self) -> None:
        """Render in a thread of its own, so a 50 ms render never stalls the arm or the CAN node
        (numpy and OpenCV release the GIL while they work)."""
        if not self.pumps:
            return
        sys.setswitchinterval(0.0005)
        self._thread = threading.Thread(target=self._loop, name="camera-pump", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            if not any(p.pump() for p in self.pumps):
                time.sleep(0.002)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for p in self.pumps:
            p.close()
        if self.score_out:
            from sim_devices.scorer import score

            Path(self.score_out).write_text(json.dumps(score(self.world).to_dict(), indent=2))
