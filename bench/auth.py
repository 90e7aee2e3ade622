#!/usr/bin/env python3
"""What authentication costs per message: a FORCE sample (the 128 Hz stream) and an ARM_COMMAND
published and received on one memq:// Bus, signed and checked (the default) against the same
without authentication (``--insecure`` mode), in microseconds of this process's CPU.

The lockstep runtime publishes about 250 authenticated messages per simulated second and a
trial takes ~2000 simulated seconds; on the rig the sampler signs 128 FORCE samples a second
(its whole CPU share is measured by bench/sampler_soak.py).

    .venv/bin/python bench/auth.py [--messages 20000] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards import channels
from ards.auth import Authenticator
from ards.lcm_bus import Bus


def per_message_us(channel: str, n: int, auth: Authenticator) -> float:
    bus = Bus("memq://", "", auth=auth)
    got = [0]

    def on_msg(_m: object) -> None:
        got[0] += 1

    bus.subscribe(channel, on_msg)
    msg = channels.channel(channel).msg_class()
    t0 = time.process_time()
    for _ in range(n):
        bus.publish(channel, msg)
        bus.drain()
    cpu = time.process_time() - t0
    assert got[0] == n, f"{channel}: {got[0]} of {n} received"
    return cpu / n * 1e6


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--messages", type=int, default=20_000, help="per channel and mode")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args()
    if args.messages < 100:
        print("bench/auth.py: --messages must be >= 100", file=sys.stderr)
        return 2
    rows = {}
    for ch in (channels.FORCE, channels.ARM_COMMAND):
        plain = per_message_us(ch, args.messages, Authenticator.insecure())
        signed = per_message_us(ch, args.messages, Authenticator.ephemeral())
        rows[ch] = {
            "plain_us": round(plain, 2),
            "signed_us": round(signed, 2),
            "cost_us": round(signed - plain, 2),
        }
        print(f"auth: {ch} done", file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"messages": args.messages, "per_message": rows}))
    else:
        print(f"publish + receive on memq://, CPU us per message ({args.messages} each)")
        print(f"{'channel':14s}{'plain':>10s}{'signed':>10s}{'cost':>10s}")
        for ch, r in rows.items():
            print(f"{ch:14s}{r['plain_us']:10.2f}{r['signed_us']:10.2f}{r['cost_us']:10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
