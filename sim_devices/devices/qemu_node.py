"""The sensor-node firmware image (firmware_proto/board/mps2_an385) running in QEMU.

QEMU's ``mps2-an385`` (a Cortex-M3 at 25 MHz) runs the image with its UART0, the node's link
in Transport 2 of PROTOCOL.md, on a pseudo-terminal that ``ards sampler --source uart`` opens
like a USB serial adapter, and its UART1 (the firmware's statistics, ``ardsfw stats k=v ...``
once per emulated second) in a file. The pty's traffic from the node is also logged by QEMU
(``-chardev pty,logfile=``), so a test reads the node's own frames next to what the sampler
published. The QEMU machine protocol (QMP, via ``qemu.qmp``) resets the board.

``-icount shift=5``: the emulated CPU executes one instruction per 32 ns and every timer reads
the instruction-counted clock, so emulated time inside a run of code is deterministic; while
the firmware sleeps (WFI) QEMU lets emulated time follow the host's clock (``sleep=on``), so
the node keeps real time for the sampler on the other end.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ards import proto
from ards.sampler.uart_source import SerialLink

REPO = Path(__file__).resolve().parents[2]  # sim_devices/devices/ -> the repository
BOARD_DIR = REPO / "firmware_proto" / "board" / "mps2_an385"
BUILD_DIR = REPO / "build" / "firmware" / "mps2_an385"
MACHINE = "mps2-an385"
SYSCLK_HZ = 25_000_000  # the AN385's SYSCLK (QEMU's mps2.c); the image's board_sysclk_hz
ICOUNT_SHIFT = 5  # 2^5 ns per instruction: 31.25 MIPS, about a Cortex-M3 at 25 MHz


def missing_tools() -> str:
    """Why the image cannot be built and run here ("" when it can)."""
    need = {"arm-none-eabi-gcc": "gcc-arm-none-eabi", "qemu-system-arm": "qemu-system-arm"}
    lacking = [pkg for tool, pkg in need.items() if shutil.which(tool) is None]
    if lacking:
        return (
            f"{', '.join(lacking)} not installed "
            "(ARDS_SETUP_EXTRAS=firmware bash scripts/setup.sh installs them)"
        )
    return ""


def build_image(build_dir: Path = BUILD_DIR, rate_hz: int = 128, extra_cflags: str = "") -> Path:
    """Builds the image with its Makefile (a no-op when up to date); returns the ELF path.
    ``extra_cflags`` (test images, e.g. ``-DFW_TEST_HANG_AFTER_S=1``) wants its own build_dir."""
    cmd = ["make", "-s", "-C", str(BOARD_DIR), f"BUILD={build_dir}", f"RATE_HZ={rate_hz}"]
    cmd.append(f"EXTRA_CFLAGS={extra_cflags}")
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"firmware build failed: {done.stderr.strip() or done.stdout.strip()}")
    return build_dir / "node.elf"


def parse_stats(line: str) -> dict[str, int]:
    """One ``ardsfw stats k=v ...`` line of the debug UART as a dict."""
    fields = line.split()[2:]
    return {k: int(v) for k, _, v in (f.partition("=") for f in fields)}


@dataclass(frozen=True)
class NodeFrame:
    """A frame the node sent, as QEMU logged it, and its position in the stream."""

    index: int  # the packet's number in the log
    message: proto.Message


class NodeClient:
    """The host side of the link by hand (tests, the bench): one command, then its ACK."""

    def __init__(self, pty: str) -> None:
        self.link = SerialLink(pty)
        self.link.open()
        self.token = 0

    def command(
        self, command: proto.Command, arg: int = 0, version: int = proto.PROTO_VERSION
    ) -> proto.Ack:
        self.token = (self.token + 1) & 0xFF
        frame = proto.encode(proto.CommandFrame(1, command, self.token, version, arg))
        self.link.send(frame)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            got = self.link.recv(0.05)
            if got is None:
                continue
            msg = proto.decode(*got)
            if isinstance(msg, proto.Ack) and msg.token == self.token:
                return msg
        raise TimeoutError(f"no ACK to {command.name} (token {self.token})")

    def drain(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.link.recv(0.05)

    def close(self) -> None:
        self.link.close()


class QemuNode:
    """The image running in QEMU; a context manager that stops QEMU at the end."""

    def __init__(
        self,
        image: Path,
        workdir: Path,
        *,
        icount_shift: int = ICOUNT_SHIFT,
        realtime_priority: int = 0,
        qemu: str = "",
    ) -> None:
        """``realtime_priority``: run QEMU under SCHED_FIFO at this priority (0: normal), so a
        loaded host wakes the sleeping board on time (the emulated board only sleeps late when
        QEMU itself is scheduled late)."""
        self.image = image
        self.realtime_priority = realtime_priority
        self.workdir = workdir
        self.icount_shift = icount_shift
        self.qemu = qemu or "qemu-system-arm"
        self.uart_log = workdir / "uart0.log"
        self.debug_log = workdir / "uart1.log"
        self.qmp_path = workdir / "qmp.sock"
        if len(str(self.qmp_path)) > 100:  # a Unix socket's path has room for 107 bytes
            self.qmp_path = Path(tempfile.mkdtemp(prefix="ards-qmp-")) / "qmp.sock"
        self.qemu_log = workdir / "qemu.log"
        self.proc: subprocess.Popen[bytes] | None = None
        self.pty = ""
        self._qmp: Any = None

    def command(self) -> list[str]:
        return [
            self.qemu, "-M", MACHINE, "-nodefaults", "-display", "none", "-monitor", "none",
            "-nic", "none", "-kernel", str(self.image), "-icount", f"shift={self.icount_shift}",
            "-chardev", f"pty,id=node,logfile={self.uart_log}", "-serial", "chardev:node",
            "-chardev", f"file,id=dbg,path={self.debug_log}", "-serial", "chardev:dbg",
            "-qmp", f"unix:{self.qmp_path},server=on,wait=off",
        ]  # fmt: skip

    def start(self, timeout_s: float = 10.0) -> QemuNode:
        from qemu.qmp.legacy import QEMUMonitorProtocol  # the dev extra: only tests start QEMU

        self.workdir.mkdir(parents=True, exist_ok=True)
        for p in (self.uart_log, self.debug_log, self.qmp_path):
            p.unlink(missing_ok=True)
        with self.qemu_log.open("wb") as log:  # a file, not a pipe that nobody drains
            self.proc = subprocess.Popen(
                self.command(), stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                preexec_fn=self._set_priority,
            )  # fmt: skip
        deadline = time.monotonic() + timeout_s
        while not self.qmp_path.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                out = self.qemu_log.read_text(errors="replace").strip()
                raise RuntimeError(f"QEMU did not start: {out}")
            time.sleep(0.02)
        self._qmp = QEMUMonitorProtocol(str(self.qmp_path))
        self._qmp.connect()
        for dev in self._qmp.cmd("query-chardev"):
            if dev["label"] == "node":
                self.pty = dev["filename"].removeprefix("pty:")
        if not self.pty:
            self.stop()
            raise RuntimeError("QEMU gave the node UART no pty")
        return self

    def _set_priority(self) -> None:
        if self.realtime_priority:
            # Not fatal: without it the board wakes late on a loaded host, which a test sees
            # in the firmware's statistics (irq_max) and in the node's own GAP_BEFORE flags.
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))

    def system_reset(self) -> None:
        """The board's reset (as the reset button would): the firmware boots again."""
        self._qmp.cmd("system_reset")

    def stop(self) -> None:
        if self._qmp is not None:
            with contextlib.suppress(Exception):
                self._qmp.cmd("quit")
            with contextlib.suppress(Exception):
                self._qmp.close()
            self._qmp = None
        if self.proc is not None:
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.proc = None

    def __enter__(self) -> QemuNode:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- what the node sent ----------------------------------------------------------------

    def frames(self) -> list[NodeFrame]:
        """Every frame the node has sent so far (QEMU's log of the pty), decoded; a packet
        that does not decode raises (the link in QEMU loses nothing)."""
        data = self.uart_log.read_bytes() if self.uart_log.exists() else b""
        rx = proto.UartReceiver()
        out = [NodeFrame(i, proto.decode(*f)) for i, f in enumerate(rx.feed(data))]
        if rx.errors:
            raise proto.ProtocolError(rx.errors[0].code, f"node stream: {rx.errors[0]}")
        return out

    def stats(self) -> list[dict[str, int]]:
        """The firmware's statistics lines so far (debug UART), oldest first."""
        text = self.debug_log.read_text(errors="replace") if self.debug_log.exists() else ""
        return [parse_stats(line) for line in text.splitlines() if line.startswith("ardsfw stats")]

    def boots(self) -> int:
        text = self.debug_log.read_text(errors="replace") if self.debug_log.exists() else ""
        return sum(line.startswith("ardsfw boot") for line in text.splitlines())
