"""What the operator page costs: the vision process's preview (a frame processed with masks,
rectified, drawn and JPEG-encoded, 2 per second) against a plain detector frame, and the
server's work per push (state snapshot + last-minute traces as JSON) with a full minute held.
Prints figures; asserts nothing.

    .venv/bin/python bench/operator_page.py [--frames 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from ards import channels
from ards.operator.preview import PreviewDetector
from ards.operator.state import Limits, OperatorState
from ards.vision import DeflectionDetector, DetectorConfig
from ards.workflow.config import WorkflowConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vision import render_frames


def median_ms(times: list[float]) -> float:
    return round(1000 * float(np.median(times)), 2)


def bench_preview(n: int, tmp: Path) -> dict[str, float]:
    path, initial, frames, _ = render_frames(n, 1, tmp)
    det = DeflectionDetector(path, DetectorConfig())
    det.set_baseline(*initial)
    plain, preview, drawn = [], [], []
    wrapped = PreviewDetector(det, tmp / "preview.jpg", time.monotonic, every_s=0.0)
    for f in frames:
        t = time.perf_counter()
        det.process(*f)
        plain.append(time.perf_counter() - t)
        t = time.perf_counter()
        wrapped.process(*f)
        preview.append(time.perf_counter() - t)
        t = time.perf_counter()
        wrapped.flush()
        drawn.append(time.perf_counter() - t)
    size = (tmp / "preview.jpg").stat().st_size
    return {
        "detector_frame_ms": median_ms(plain),
        "preview_frame_ms": median_ms(preview),
        "preview_extra_ms": round(median_ms(preview) - median_ms(plain), 2),
        "preview_drawing_ms": median_ms(drawn),  # in the preview thread, after process()
        "preview_jpeg_bytes": size,
    }


def bench_push(reps: int = 20) -> dict[str, float]:
    state = OperatorState(Limits.from_config(WorkflowConfig()))
    force = channels.message_class("force_sample_t")()
    defl = channels.message_class("deflection_t")()
    wf = channels.message_class("workflow_state_t")()
    wf.phase = 2
    for i in range(128 * 120):  # two minutes of FORCE, DEFLECTION at 20 Hz, WORKFLOW at 10 Hz
        t = i / 128
        force.force_n = float(np.sin(t))
        state.on_event(channels.FORCE, force, t)
        if i % 6 == 0:
            state.on_event(channels.DEFLECTION, defl, t)
        if i % 13 == 0:
            state.on_event(channels.WORKFLOW, wf, t)
    t_end = 120.0
    full, incr = [], []
    for _ in range(reps):
        t = time.perf_counter()
        full_json = json.dumps(state.snapshot(t_end) | state.traces(t_end))
        full.append(time.perf_counter() - t)
        t = time.perf_counter()
        incr_json = json.dumps(state.snapshot(t_end) | state.traces(t_end, since=t_end - 0.2))
        incr.append(time.perf_counter() - t)
    return {
        "first_message_ms": median_ms(full),
        "first_message_bytes": len(full_json),
        "push_ms": median_ms(incr),
        "push_bytes": len(incr_json),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10, help="rendered stereo pairs")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    if args.frames < 1:
        print("bench/operator_page.py: --frames must be >= 1", file=sys.stderr)
        return 2
    print(f"[bench/operator] rendering {args.frames} pairs", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = {"preview": bench_preview(args.frames, Path(tmp)), "server": bench_push()}
    if args.json:
        print(json.dumps(out))
    else:
        p, s = out["preview"], out["server"]
        print(
            f"preview: {p['preview_frame_ms']} ms for a previewed frame against "
            f"{p['detector_frame_ms']} ms plain (+{p['preview_extra_ms']} ms, 2 per second), "
            f"then {p['preview_drawing_ms']} ms drawing in its own thread, "
            f"{p['preview_jpeg_bytes']} B JPEG\n"
            f"server: {s['push_ms']} ms and {s['push_bytes']} B per push (5 per second per page); "
            f"first message {s['first_message_ms']} ms, {s['first_message_bytes']} B"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
