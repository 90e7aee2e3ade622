"""``ards vision``: the vision service as its own process (camera -> detector -> DEFLECTION)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit
from ards.lcm_bus import Bus, add_lcm_arguments


def run(args: argparse.Namespace) -> int:
    from ards.cameras import open_stereo
    from ards.rig.vision_process import run_vision
    from ards.services.frame_record import FrameRecorder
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
    source, detector = wrap(args, source, detector, clock)
    recorder = None
    if args.record:
        if args.record_every < 1:
            raise CliError(f"--record-every {args.record_every}: must be >= 1")
        config = Path(args.detector_config) if args.detector_config else None
        recorder = FrameRecorder(Path(args.record), args.record_every, Path(args.calib), config)
    service = VisionService(bus, source, detector, clock, rate_hz=args.rate, recorder=recorder)
    stats = run_vision(bus, service, clock=clock, duration_s=args.duration)
    emit(args, stats | {"auth": bus.auth_summary()})
    return 0


def wrap(args: argparse.Namespace, source: Any, detector: Any, clock: Any) -> tuple[Any, Any]:
    """The operator page's preview (--preview) around the camera and the detector: it sees the
    frames the detector sees."""
    if args.preview:
        if args.preview_hz <= 0:
            raise CliError(f"--preview-hz {args.preview_hz}: must be > 0")
        from ards.operator.preview import PreviewDetector

        history = Path(args.preview_history) if args.preview_history else None
        preview = PreviewDetector(
            detector, Path(args.preview), clock, 1.0 / args.preview_hz, history_dir=history
        )
        inner = source

        class Seq:  # names the preview history by the camera's frame counter
            def read(self) -> Any:
                frame = inner.read()
                if frame is not None:
                    preview.frame_seq = frame.seq
                return frame

        source, detector = Seq(), preview
    return source, detector


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "vision",
        parents=[JSON_PARENT],
        help="run the vision service: stereo camera -> DEFLECTION over LCM",
    )
    add_lcm_arguments(p)
    p.add_argument("--stereo", required=True, help="stereo camera: shm:NAME or cv:LEFT,RIGHT")
    p.add_argument("--calib", required=True, help="MSCS calibration (OpenCV YAML)")
    p.add_argument("--detector-config", help="detector TOML (default: the shipped detector.toml)")
    p.add_argument("--rate", type=float, default=20.0, help="frames per second to process")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--record", metavar="DIR", help="save the baseline and frames for ards replay")
    p.add_argument("--record-every", type=int, default=20, help="save every N-th processed frame")
    p.add_argument("--preview", metavar="JPG", help="write the operator page's stereo preview here")
    p.add_argument("--preview-hz", type=float, default=2.0, help="previews per second")
    p.add_argument("--preview-history", metavar="DIR", help="keep a preview every 2 s here")
    p.set_defaults(func=run)
