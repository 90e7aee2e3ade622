"""Camera sources for the rig runtime.

Every source has ``read() -> frame | None`` (the same interface as the simulated cameras in
``sim_devices.rendering.cameras``): stereo frames carry ``utime, seq, left, right``; overview
frames carry ``utime, seq, image``. ``open_stereo`` and ``open_overview`` build one from a spec
string:

* ``shm:NAME``: frames published into shared memory by another process (the simulated rig, or a
  frame grabber bridge): images never travel over LCM;
* ``cv:LEFT,RIGHT`` (stereo) / ``cv:DEV`` (overview): OpenCV capture by device index or path.
"""

from __future__ import annotations

from typing import Any


def open_stereo(spec: str, **kwargs: Any) -> Any:
    kind, _, arg = spec.partition(":")
    if kind == "shm" and arg:
        from ards.cameras.shm import ShmReader, StereoView

        return StereoView(ShmReader(arg, **kwargs))
    if kind == "cv" and "," in arg:
        from ards.cameras.opencv import OpenCvStereoSource

        left, right = arg.split(",", 1)
        return OpenCvStereoSource(left, right, **kwargs)
    raise ValueError(f"stereo camera {spec!r}: expected shm:NAME or cv:LEFT,RIGHT")


def open_overview(spec: str, **kwargs: Any) -> Any:
    kind, _, arg = spec.partition(":")
    if kind == "shm" and arg:
        from ards.cameras.shm import OverviewView, ShmReader

        return OverviewView(ShmReader(arg, **kwargs))
    if kind == "cv" and arg:
        from ards.cameras.opencv import OpenCvOverviewSource

        return OpenCvOverviewSource(arg, **kwargs)
    raise ValueError(f"overview camera {spec!r}: expected shm:NAME or cv:DEV")
