"""``ards vision``: the vision service as its own process (camera -> detector -> DEFLECTION)."""

from __future__ import annotations

import argparse
import json
import time

from ards.cli import CliError
from ards.lcm_bus import Bus, add_lcm_arguments


def run(args: argparse.Namespace) -> int:
    from ards.cameras import open_stereo
    from ards.rig.vision_process import run_vision
    from ards.services.vision import VisionService
    from ards.vision import DeflectionDetector, StereoCalibration, load_detector_config

    clock = time.monotonic
    bus = Bus.from_args(args, clock=clock)
    try:
        source = open_stereo(
            args.stereo, **({"wait_s": 30.0} if args.stereo.startswith("shm:") else {})
        )
    except (ValueError, FileNotFoundError) as exc:
        raise CliError(f"--stereo {args.stereo!r}: {exc}") from None
    detector = DeflectionDetector(
        StereoCalibration.load(args.calib), load_detector_config(args.detector_config)
    )
    service = VisionService(bus, source, detector, clock, rate_hz=args.rate)
    stats = run_vision(bus, service, clock=clock, duration_s=args.duration)
    if args.json:
        print(json.dumps(stats | {"auth": bus.auth_summary()}))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "vision", help="run the vision service: stereo camera -> DEFLECTION over LCM"
    )
    add_lcm_arguments(p)
    p.add_argument("--stereo", required=True, help="stereo camera: shm:NAME or cv:LEFT,RIGHT")
    p.add_argument("--calib", required=True, help="MSCS calibration (OpenCV YAML)")
    p.add_argument("--detector-config", help="detector TOML (default: the shipped detector.toml)")
    p.add_argument("--rate", type=float, default=20.0, help="frames per second to process")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--record", metavar="DIR", help="save the baseline and frames for ards replay")
    p.add_argument("--record-every", type=int, default=20, help="save every N-th frame")
    p.add_argument("--json", action="store_true", help="print frame statistics at the end")
    p.set_defaults(func=run)
