"""The sensor-node firmware: its size against a small MCU's budget, and its timing in QEMU.

Size: ``arm-none-eabi-size`` of the image (firmware_proto/board/mps2_an385): flash is text +
data's initial values, RAM is data + bss + the stack reserved in the linker script, next to
the budget the linker script enforces (32 KiB flash, 8 KiB RAM, a Cortex-M0+/M3 of the smallest
class); and the share of the node logic and the protocol library (node.o, proto.o).

Timing, in cycles of the board's 25 MHz clock, from the firmware's own counters (its debug
UART, once per emulated second), for every SAMPLE frame:

* ``isr_wire``: the wake-up timer's interrupt entry -> the frame's last byte off the UART: the
  firmware's own path (the node logic, the COBS/CRC encoding, the UART interrupts). Under
  ``-icount`` it is instruction-counted, so it is the same on any host.
* ``irq``: the slot's due time -> the interrupt entry. In QEMU this is the emulator waking the
  sleeping board (the host's scheduling), not the firmware; a real M3 takes 12 cycles.
* ``wire``: the slot's time (the frame's timestamp) -> the frame on the wire: both together,
  what the host sees as the sample's delay.

    .venv/bin/python bench/firmware.py                       # 10 s at 128 Hz, a table
    .venv/bin/python bench/firmware.py --rate 1000 --json
    .venv/bin/python bench/firmware.py --realtime-priority 10   # QEMU under SCHED_FIFO (root)
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards import proto

from sim_devices.devices import qemu_node

FLASH_BUDGET = 32 * 1024
RAM_BUDGET = 8 * 1024


def section_sizes(path: Path) -> dict[str, int]:
    """``size -A``: section name -> bytes."""
    out = subprocess.run(
        ["arm-none-eabi-size", "-A", str(path)], capture_output=True, text=True, check=True
    ).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def image_size(elf: Path) -> dict[str, int | float]:
    s = section_sizes(elf)
    flash = s.get(".text", 0) + s.get(".ARM.exidx", 0) + s.get(".data", 0)
    ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".stack", 0)
    objs = elf.parent / "obj"
    library = 0
    for name in ("node.o", "proto.o"):  # the node logic and protocol library, as compiled
        o = section_sizes(objs / name)
        library += sum(v for k, v in o.items() if k.startswith((".text", ".rodata")))
    return {
        "flash_bytes": flash,
        "ram_bytes": ram,
        "stack_bytes": s.get(".stack", 0),
        "flash_budget_bytes": FLASH_BUDGET,
        "ram_budget_bytes": RAM_BUDGET,
        "flash_used": flash / FLASH_BUDGET,
        "ram_used": ram / RAM_BUDGET,
        "node_and_protocol_code_bytes": library,
    }


def summarise(stats: dict[str, int], key: str) -> dict[str, float]:
    n = stats[f"{key}_n"]
    if n == 0:
        return {"n": 0}
    mean = stats[f"{key}_sum"] / n
    var = max(stats[f"{key}_sumsq"] / n - mean * mean, 0.0)
    to_us = 1e6 / qemu_node.SYSCLK_HZ
    return {
        "n": n,
        "min_cycles": stats[f"{key}_min"],
        "mean_cycles": mean,
        "max_cycles": stats[f"{key}_max"],
        "std_cycles": math.sqrt(var),
        "jitter_cycles": stats[f"{key}_max"] - stats[f"{key}_min"],
        "mean_us": mean * to_us,
        "max_us": stats[f"{key}_max"] * to_us,
    }


def run_timing(elf: Path, rate: int, seconds: float, priority: int) -> dict[str, object]:
    with (
        tempfile.TemporaryDirectory() as tmp,
        qemu_node.QemuNode(elf, Path(tmp), realtime_priority=priority) as node,
    ):
        client = qemu_node.NodeClient(node.pty)
        try:
            ack = client.command(proto.Command.START, rate)
            if ack.result != proto.Result.OK:
                raise RuntimeError(f"the node refused START {rate}: {ack.result.name}")
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                client.drain(min(1.0, t_end - time.monotonic()))
                print(f"firmware: {len(node.stats())} s emulated", file=sys.stderr, flush=True)
            client.command(proto.Command.STOP)
            client.drain(1.2)  # the next statistics line
        finally:
            client.close()
        stats = node.stats()[-1]
    return {
        "rate_hz": rate,
        "emulated_s": stats["cycles"] / qemu_node.SYSCLK_HZ,
        "samples": stats["samples"],
        "slots_lost": stats["slots_lost"],
        "tx_drops": stats["tx_drops"],
        "icount_shift": qemu_node.ICOUNT_SHIFT,
        "isr_wire": summarise(stats, "isr_wire"),
        "irq": summarise(stats, "irq"),
        "wire": summarise(stats, "wire"),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rate", type=int, default=128, help="sample rate, 1..1000 (default 128)")
    p.add_argument("--seconds", type=float, default=10.0, help="how long to sample (default 10)")
    p.add_argument("--realtime-priority", type=int, default=0, help="QEMU's SCHED_FIFO priority")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    if not proto.RATE_MIN_HZ <= args.rate <= proto.RATE_MAX_HZ:
        print(f"firmware: --rate {args.rate}: 1..1000", file=sys.stderr)
        return 2
    if args.seconds <= 0:
        print(f"firmware: --seconds {args.seconds}: must be > 0", file=sys.stderr)
        return 2
    why = qemu_node.missing_tools()
    if why:
        print(f"firmware: {why}", file=sys.stderr)
        return 2
    elf = qemu_node.build_image()
    figures = {
        "size": image_size(elf),
        "timing": run_timing(elf, args.rate, args.seconds, args.realtime_priority),
    }
    if args.json:
        print(json.dumps(figures))
        return 0
    size, timing = figures["size"], figures["timing"]
    print(
        f"image: flash {size['flash_bytes']} B of {FLASH_BUDGET} ({size['flash_used']:.0%}), "
        f"RAM {size['ram_bytes']} B of {RAM_BUDGET} ({size['ram_used']:.0%}, stack "
        f"{size['stack_bytes']} B); node logic + protocol: {size['node_and_protocol_code_bytes']} B"
    )
    print(
        f"timing at {timing['rate_hz']} Hz over {timing['emulated_s']:.1f} s emulated: "
        f"{timing['samples']} samples, {timing['slots_lost']} slots lost (25 MHz cycles)"
    )
    print(f"{'':10} {'n':>6} {'min':>8} {'mean':>10} {'max':>9} {'std':>9} {'jitter':>9}")
    for key in ("isr_wire", "irq", "wire"):
        s = timing[key]  # type: ignore[index]
        if not s["n"]:
            continue
        print(
            f"{key:10} {s['n']:6d} {s['min_cycles']:8d} {s['mean_cycles']:10.1f} "
            f"{s['max_cycles']:9d} {s['std_cycles']:9.1f} {s['jitter_cycles']:9d}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
