"""``ards keygen FILE``: a new random key for a rig's authenticated LCM streams (mode 0600).

One key per rig: the same file on the host PC and the Pi (docs/threat_model.md says how to move
and rotate it). The key id it prints names the key without revealing it.
"""

from __future__ import annotations

import argparse

from ards.auth import key_id, load_key_file, write_key_file
from ards.cli.output import JSON_PARENT, emit


def run(args: argparse.Namespace) -> int:
    if args.show_id:
        key = load_key_file(args.file)
    else:
        path = write_key_file(args.file, force=args.force)
        key = load_key_file(path)
    result = {"key_file": args.file, "key_id": key_id(key)}
    verb = "key" if args.show_id else "wrote a new key to"
    emit(args, result, f"{verb} {args.file} (mode 0600), key id {result['key_id']}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "keygen",
        parents=[JSON_PARENT],
        help="write a new rig key for the authenticated LCM streams (mode 0600)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", help="where to write it, e.g. /etc/ards/rig.key")
    p.add_argument("--force", action="store_true", help="replace an existing key (a rotation)")
    p.add_argument("--show-id", action="store_true", help="only check FILE and print its key id")
    p.set_defaults(func=run)
