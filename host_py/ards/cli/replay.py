"""``ards replay LOG``: the workflow's decisions (and the detector, with recorded frames) again,
offline, from a recorded run; reports where they differ from the recording."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit


def run(args: argparse.Namespace) -> int:
    from ards.rig.replay import read_events, replay_detector, replay_workflow
    from ards.workflow.config import load_config

    log = Path(args.log)
    if not log.is_file():
        raise CliError(f"log {log} does not exist")
    key = None
    if args.key_file:
        from ards.auth import load_key_file

        key = load_key_file(args.key_file)
    events = read_events(log, args.channel_suffix, key)
    try:
        report = replay_workflow(events, load_config(args.config), step_hz=args.step_hz)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.frames:
        replay_detector(events, Path(args.frames), report, detector_config=args.detector_config)
    data = report.to_dict()
    emit(args, data, lambda: _text(log, report, data, bool(args.frames)))
    ok = report.same_decisions and report.detector_state_mismatches == 0
    return 0 if ok else 1


def _text(log: Path, report: Any, data: dict[str, Any], frames: bool) -> str:
    verdict = "the same decisions" if report.same_decisions else "DIFFERENT decisions"
    lines = [f"{log}: {data['decisions']} recorded decisions; replay made {verdict}"]
    if not report.same_decisions:
        lines.append(f"  first difference at #{data['first_difference']}:")
        lines.append(f"    recorded: {data['recorded_at_difference']}")
        lines.append(f"    replayed: {data['replayed_at_difference']}")
    lines.append(f"  largest timing shift of a matching decision: {data['max_time_shift_s']} s")
    if frames:
        lines.append(
            f"  detector: {data['detector_frames']} frames, max |dD diff| "
            f"{data['detector_max_diff_mm']} mm, {data['detector_state_mismatches']} state "
            "mismatches"
        )
    return "\n".join(lines)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        parents=[JSON_PARENT],
        help="re-run the workflow (and detector) offline on a recorded run",
    )
    p.add_argument("log", help="LCM event log of the run (trial.lcmlog)")
    p.add_argument("--channel-suffix", default="", help="the run's channel suffix")
    p.add_argument(
        "--key-file", help="the run's key: only messages with a good tag (default: unchecked)"
    )
    p.add_argument("--config", help="workflow TOML the run used (default: the paper's values)")
    p.add_argument("--frames", help="frames recorded by `ards vision --record DIR`")
    p.add_argument("--detector-config", help="detector TOML the run used")
    p.add_argument("--step-hz", type=float, default=100.0, help="supervisor step rate")
    p.set_defaults(func=run)
