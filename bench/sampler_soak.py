#!/usr/bin/env python3
"""Soak benchmark of the force sampler against the emulated ADS1115, side by side with the naive
baseline (a loop that reads the conversion register and sleeps 1/128 s), in the same run.

Both run as their own processes, each with its own emulated chip at the same oscillator error,
and publish FORCE over udpm LCM on loopback; this process receives both and measures:

* captured fraction: distinct conversions read / conversions the chip produced (the emulator's
  own count), and duplicates (conversions read more than once);
* publish latency: FORCE received here minus utime_sample (when the sample was read), p50/p99;
* CPU share of each process (its CPU seconds / wall seconds; the sampler's includes its
  in-process emulator). Both sign every FORCE sample with a key made for the run (the rig's
  authentication, docs/security.md); ``--insecure`` measures them without it.

The target for the sampler: every conversion exactly once over 10 minutes, p99 < 2 ms.

    .venv/bin/python bench/sampler_soak.py --seconds 600 --osc-error 0.05 --json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
from ards import channels
from ards.auth import Authenticator, payload_of, write_key_file
from ards.lcm_bus import DEFAULT_LCM_URL, Bus

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def baseline_child(args: argparse.Namespace) -> int:
    """The naive loop: read the conversion register, publish, sleep 1/128 s."""
    from sim_devices.devices.force_waveform import build_sim_chip

    chip, _cell = build_sim_chip(time.monotonic, osc_error=args.osc_error)
    cont_128 = (0b001 << 9) | (0b100 << 5)  # AIN0-AIN1, +-4.096 V, continuous, 128 SPS
    chip.write_i2c_block_data(0x48, 1, [cont_128 >> 8, cont_128 & 0xFF])
    bus = Bus(args.lcm_url, args.suffix, clock=time.monotonic, auth=_auth(args))
    cls = channels.channel(channels.FORCE).msg_class
    t_end = time.monotonic() + args.seconds
    seq = 0
    while time.monotonic() < t_end:
        hi, lo = chip.read_i2c_block_data(0x48, 0, 2)
        t_read = time.monotonic()
        raw = int.from_bytes(bytes([hi, lo]), "big", signed=True)
        msg = cls()
        msg.utime = msg.utime_sample = int(t_read * 1e6)
        msg.seq, msg.raw = seq, raw
        msg.volts = raw * 4.096 / 32768
        msg.force_n = (msg.volts - 0.2) / 0.5
        bus.publish(channels.FORCE, msg)
        seq += 1
        time.sleep(1 / 128)
    st = chip.stats
    print(
        json.dumps(
            {
                "samples_total": seq,
                "cpu_s": time.process_time(),
                "emulator": {
                    "true_rate_hz": chip.true_rate_hz,
                    "produced": st.produced,
                    "distinct_read": st.distinct_read,
                    "duplicate_reads": st.duplicate_reads,
                    "missed": st.missed,
                },
            }
        )
    )
    return 0


class Receiver:
    def __init__(self) -> None:
        self.latency_ms: list[float] = []
        self.count = 0

    def __call__(self, msg: Any) -> None:
        self.count += 1
        self.latency_ms.append((time.monotonic() - msg.utime_sample / 1e6) * 1e3)


def figures(name: str, summary: dict[str, Any], rx: Receiver, wall_s: float) -> dict[str, Any]:
    emu = summary["emulator"]
    distinct = emu.get("distinct_read", emu.get("reads", 0) - emu.get("duplicate_reads", 0))
    lat = np.array(rx.latency_ms) if rx.latency_ms else np.array([np.nan])
    return {
        "name": name,
        "conversions_produced": emu["produced"],
        "distinct_read": distinct,
        "captured_fraction": distinct / emu["produced"] if emu["produced"] else 0.0,
        "missed": emu["missed"],
        "duplicates": emu["duplicate_reads"],
        "published": summary["samples_total"],
        "received": rx.count,
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p99_ms": float(np.percentile(lat, 99)),
        "latency_max_ms": float(np.max(lat)),
        "cpu_share": summary["cpu_s"] / wall_s,
        "true_rate_hz": emu["true_rate_hz"],
        "rate_measured_hz": summary.get("rate_measured_hz"),
        "publish_delay_p99_ms": summary.get("publish_delay_p99_ms"),
        "loop_stalls": summary.get("loop_stalls"),
        "loop_stall_max_ms": summary.get("loop_stall_max_ms"),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seconds", type=float, default=600.0, help="soak length (default 600)")
    p.add_argument("--osc-error", type=float, default=0.05, help="chip oscillator error, fraction")
    p.add_argument("--lcm-url", default=DEFAULT_LCM_URL)
    p.add_argument(
        "--realtime-priority", type=int, default=0, help="SCHED_FIFO for the sampler and receiver"
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument(
        "--insecure", action="store_true", help="no authentication (the cost without it)"
    )
    p.add_argument("--key-file", help=argparse.SUPPRESS)  # the children's key
    p.add_argument("--baseline-child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--suffix", default="", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.seconds <= 0 or not -0.2 <= args.osc_error <= 0.2:
        print("sampler_soak: --seconds > 0 and --osc-error in -0.2..0.2", file=sys.stderr)
        return 2
    if args.baseline_child:
        return baseline_child(args)

    if args.realtime_priority:  # the receiver too, so its own scheduling adds less latency
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
        except OSError as exc:
            print(f"sampler_soak: no real-time priority ({exc})", file=sys.stderr)
    tag = uuid.uuid4().hex[:8]
    suffix_s, suffix_b = f"_soakS{tag}", f"_soakB{tag}"
    key_dir = tempfile.TemporaryDirectory(prefix="ards-soak-")
    if not args.insecure:  # both sign every FORCE sample, as on the rig
        args.key_file = str(write_key_file(Path(key_dir.name) / "rig.key"))
    auth_opts = ["--insecure"] if args.insecure else ["--key-file", args.key_file]
    bus = Bus(args.lcm_url, "", clock=time.monotonic, auth=_auth(args))
    rx_s, rx_b = Receiver(), Receiver()
    bus.lc.subscribe(channels.FORCE + suffix_s, lambda _c, d: rx_s(_decode(d)))
    bus.lc.subscribe(channels.FORCE + suffix_b, lambda _c, d: rx_b(_decode(d)))
    sampler_cmd = [sys.executable, "-m", "ards", "sampler", "--source", "sim"]
    sampler_cmd += ["--sim-osc-error", str(args.osc_error), "--duration", str(args.seconds)]
    sampler_cmd += ["--lcm-url", args.lcm_url, "--channel-suffix", suffix_s, "--json"]
    sampler_cmd += ["--realtime-priority", str(args.realtime_priority), *auth_opts]
    baseline_cmd = [sys.executable, os.path.abspath(__file__), "--baseline-child"]
    baseline_cmd += ["--seconds", str(args.seconds), "--osc-error", str(args.osc_error)]
    baseline_cmd += ["--lcm-url", args.lcm_url, "--suffix", suffix_b, *auth_opts]
    t0 = time.monotonic()
    procs = {
        "sampler": subprocess.Popen(sampler_cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL),
        "naive": subprocess.Popen(baseline_cmd, stdout=subprocess.PIPE, cwd=REPO),
    }
    next_report = t0 + 10
    while any(pr.poll() is None for pr in procs.values()):
        bus.handle(0.05)
        if time.monotonic() >= next_report:
            print(
                f"soak: {time.monotonic() - t0:.0f}/{args.seconds:.0f} s, received sampler "
                f"{rx_s.count}, naive {rx_b.count}",
                file=sys.stderr,
                flush=True,
            )
            next_report += 10
    wall = time.monotonic() - t0
    bus.drain()
    summaries = {name: json.loads(pr.communicate()[0]) for name, pr in procs.items()}
    key_dir.cleanup()
    result = {
        "seconds": args.seconds,
        "osc_error": args.osc_error,
        "authentication": not args.insecure,
        "sampler": figures("sampler (continuous + ALERT/RDY)", summaries["sampler"], rx_s, wall),
        "naive": figures("naive (read, sleep 1/128 s)", summaries["naive"], rx_b, wall),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        keys = [
            "conversions_produced", "captured_fraction", "missed", "duplicates", "received",
            "latency_p50_ms", "latency_p99_ms", "latency_max_ms", "publish_delay_p99_ms",
            "cpu_share", "loop_stalls",
        ]  # fmt: skip
        print(f"soak {args.seconds:.0f} s, chip oscillator {args.osc_error:+.1%}")
        print(f"{'':24s}{'sampler':>14s}{'naive':>14s}")
        for k in keys:
            cells = [result["sampler"][k], result["naive"][k]]
            print(f"{k:24s}" + "".join(_cell(c) for c in cells))
    return 0


def _cell(value: Any) -> str:
    if value is None:
        return f"{'-':>14s}"
    return f"{value:>14.4f}" if isinstance(value, float) else f"{value:>14d}"


def _decode(data: bytes) -> Any:
    return channels.channel(channels.FORCE).msg_class.decode(payload_of(data))


def _auth(args: argparse.Namespace) -> Authenticator:
    if args.insecure:
        return Authenticator.insecure()
    return Authenticator.from_key_file(args.key_file)


if __name__ == "__main__":
    sys.exit(main())
