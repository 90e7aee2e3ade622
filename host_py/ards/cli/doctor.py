"""``ards doctor``: check what a user's machine needs and say what to do for each missing thing."""

from __future__ import annotations

import argparse
import importlib
import subprocess
from collections.abc import Callable
from dataclasses import asdict, dataclass

from ards.cli.output import JSON_PARENT, emit
from ards.lcm_bus import DEFAULT_LCM_URL, MULTICAST_FIX, add_lcm_arguments


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ""


def check_multicast_route() -> Check:
    try:
        out = subprocess.run(
            ["ip", "route", "get", "239.255.76.67"], capture_output=True, text=True, timeout=5
        )
    except FileNotFoundError:
        return Check("multicast route", False, "`ip` not found", "apt-get install iproute2")
    text = (out.stdout + out.stderr).strip()
    ok = out.returncode == 0 and " dev lo" in text
    return Check(
        "multicast route",
        ok,
        text.splitlines()[0] if text else "no output",
        "" if ok else MULTICAST_FIX,
    )


def check_lcm_loopback() -> Check:
    from ards.cli.lcm_check import self_round_trip

    try:
        ms = self_round_trip(DEFAULT_LCM_URL, timeout_s=2.0)
    except Exception as exc:
        return Check("LCM over udpm loopback", False, str(exc), MULTICAST_FIX)
    return Check("LCM over udpm loopback", True, f"round trip {ms:.2f} ms")


def check_module(
    module: str, what: str, fix: str, describe: Callable[[object], str] | None = None
) -> Check:
    try:
        mod = importlib.import_module(module)
    except Exception as exc:
        return Check(what, False, f"import {module}: {exc}", fix)
    return Check(what, True, describe(mod) if describe else getattr(mod, "__version__", "ok"))


def check_host_module() -> Check:
    def describe(mod: object) -> str:
        info = mod.build_info()  # type: ignore[attr-defined]
        return ", ".join(f"{k} {v}" for k, v in info.items())

    return check_module(
        "ards._host",
        "C++ vision core (ards._host, OpenCV, Eigen)",
        "make build (needs libopencv-dev libeigen3-dev; the Pi profile leaves it out on purpose)",
        describe,
    )


def check_cnn_model() -> Check:
    what = "completion CNN model"
    try:
        completion = importlib.import_module("ards.completion")
    except ModuleNotFoundError as exc:
        if exc.name == "ards.completion":
            return Check(what, False, "ards.completion is not installed", "reinstall ards")
        # Something ards.completion imports (cv2 on the Pi profile, say) is missing.
        return Check(
            what,
            False,
            f"import ards.completion: it imports {exc.name or exc}, which is missing ({exc})",
            "pip install '.[host]' (the Pi profile leaves the completion CNN out on purpose)",
        )
    except Exception as exc:  # e.g. an ImportError from an extension without its libraries
        return Check(what, False, f"import ards.completion failed: {type(exc).__name__}: {exc}")
    path = completion.default_model_path()
    ok = path.exists()
    return Check(
        what,
        ok,
        str(path),
        "" if ok else "ards completion train (see model card)",
    )


DEFAULT_KEY_FILE = "/etc/ards/rig.key"


def check_key_file(key_file: str | None) -> Check:
    """The rig's key: usable by this user and by nobody else. Without one (a development
    machine) that is fine: `ards up --sim`, `ards trial` and the tests make their own."""
    from pathlib import Path

    from ards.auth import AuthError, key_id, load_key_file

    what = "rig key (authenticated LCM streams)"
    path = key_file or (DEFAULT_KEY_FILE if Path(DEFAULT_KEY_FILE).exists() else None)
    if path is None:
        return Check(what, True, f"none here ({DEFAULT_KEY_FILE}): needed on a rig only")
    try:
        key = load_key_file(path)
    except AuthError as exc:
        return Check(what, False, str(exc), f"chmod 600 {path}, or `ards keygen {path}`")
    return Check(what, True, f"{path}, key id {key_id(key)} (the same on the Pi and the host)")


def check_bus_authentication(args: argparse.Namespace) -> Check:
    """Listen to the bus for ``--listen`` seconds: who is heard on the authenticated channels
    with a good tag, and what was refused (another rig's key, a replay, a plain publisher)."""
    import time

    from ards import channels
    from ards.lcm_bus import Bus

    what = f"authenticated streams on {args.lcm_url}{' ' + args.channel_suffix or ''}"
    try:
        bus = Bus.from_args(args, ephemeral_ok=False)
    except Exception as exc:
        return Check(what, False, str(exc))
    for ch in channels.registry().values():
        if ch.authenticated:
            bus.subscribe(ch.name, lambda _m: None)
    end = time.monotonic() + args.listen
    while time.monotonic() < end:
        bus.handle(0.05)
    s = bus.auth_summary()
    senders = {k.split("/")[1] for k in s["accepted_by_sender"]}
    heard = ", ".join(f"{ch} {n}" for ch, n in sorted(bus.stats.received.items()) if n) or "nothing"
    detail = f"{args.listen:g} s: accepted from {len(senders)} sender(s) ({heard}); "
    detail += bus.refusal_report()
    if s["refused_by_sender"]:
        detail += " [by sender: " + ", ".join(f"{k} {n}" for k, n in s["refused_by_sender"].items())
        detail += "]"
    ok = not bus.stats.refused and bus.auth.secure
    fix = "" if ok else "a process with another key or none (docs/threat_model.md: rotating keys)"
    if not bus.auth.secure:
        fix = "authentication is off (--insecure)"
    return Check(what, ok, detail, fix)


def all_checks(args: argparse.Namespace | None = None) -> list[Check]:
    key_file = getattr(args, "key_file", None)
    extra = []
    if args is not None and args.listen > 0:
        extra.append(check_bus_authentication(args))
    return [
        check_multicast_route(),
        check_lcm_loopback(),
        check_module(
            "ards_msgs", "LCM types (ards_msgs)", "make build (generates them with lcm-gen)"
        ),
        check_host_module(),
        check_module("cv2", "OpenCV for Python (cv2)", "pip install '.[host]'"),
        check_module("onnxruntime", "onnxruntime (CNN inference)", "pip install '.[host]'"),
        check_module("smbus2", "smbus2 (ADS1115 over I2C)", "pip install smbus2"),
        check_module("can", "python-can (CAN sensor node)", "pip install python-can"),
        check_cnn_model(),
        check_key_file(key_file),
        *extra,
    ]


def run(args: argparse.Namespace) -> int:
    checks = all_checks(args)
    lines = []
    for c in checks:
        lines.append(f"[{'ok  ' if c.ok else 'MISS'}] {c.name}: {c.detail}")
        if not c.ok and c.fix:
            lines.append(f"       fix: {c.fix}")
    emit(args, [asdict(c) for c in checks], "\n".join(lines), indent=2)
    return 0 if all(c.ok for c in checks) else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "doctor",
        parents=[JSON_PARENT],
        help="check this machine's set-up and say how to fix what is missing",
    )
    p.add_argument(
        "--listen",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="listen this long to the rig's bus (--lcm-url, --key-file): senders heard and "
        "messages refused per channel and sender",
    )
    add_lcm_arguments(p)
    p.set_defaults(func=run)
