"""``ards unwrap LOG OUT``: a recorded log with the authentication envelopes taken off.

A rig's log keeps every safety-relevant message inside its ``signed_t`` envelope (the evidence
that the rig's own processes sent it). ``lcm-spy``, ``lcm-logplayer`` into other tools, and
export scripts want the plain messages: this writes the same events, at the same times, with
each envelope replaced by the message inside. With ``--key-file`` only messages whose tag is
good are kept (another rig heard on the same group, or a forgery, is left out and counted).
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit


def run(args: argparse.Namespace) -> int:
    import lcm

    from ards.auth import load_key_file, read_log

    src, dst = Path(args.log), Path(args.out)
    if not src.is_file():
        raise CliError(f"log {src} does not exist")
    if dst.resolve() == src.resolve():
        raise CliError("OUT must be another file than LOG")
    key = load_key_file(args.key_file) if args.key_file else None
    refused: Counter[str] = Counter()
    written: Counter[str] = Counter()
    out = lcm.EventLog(str(dst), "w", overwrite=True)
    try:
        for ts, name, data in read_log(src, args.channel_suffix, key, refused):
            out.write_event(ts, name + args.channel_suffix, data)
            written[name] += 1
    finally:
        out.close()
    result = {
        "out": str(dst),
        "events": sum(written.values()),
        "refused": dict(refused),
        "checked": key is not None,
    }
    note = f", {sum(refused.values())} with a bad tag left out" if refused else ""
    check = "tags checked" if key is not None else "tags not checked (no --key-file)"
    emit(args, result, f"wrote {result['events']} events to {dst} ({check}{note})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "unwrap",
        parents=[JSON_PARENT],
        help="a recorded log without the authentication envelopes (for lcm-spy, exports)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("log", help="LCM event log of a run (trial.lcmlog)")
    p.add_argument("out", help="the plain log to write")
    p.add_argument("--channel-suffix", default="", help="the run's channel suffix")
    p.add_argument("--key-file", help="keep only messages with a good tag under this key")
    p.set_defaults(func=run)
