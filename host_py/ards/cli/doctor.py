"""``ards doctor``: check what a user's machine needs and say what to do for each missing thing."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
from collections.abc import Callable
from dataclasses import asdict, dataclass

from ards.lcm_bus import DEFAULT_LCM_URL, MULTICAST_FIX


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


def all_checks() -> list[Check]:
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
    ]


def run(args: argparse.Namespace) -> int:
    checks = all_checks()
    if args.json:
        print(json.dumps([asdict(c) for c in checks], indent=2))
    else:
        for c in checks:
            mark = "ok  " if c.ok else "MISS"
            print(f"[{mark}] {c.name}: {c.detail}")
            if not c.ok and c.fix:
                print(f"       fix: {c.fix}")
    return 0 if all(c.ok for c in checks) else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "doctor", help="check this machine's set-up and say how to fix what is missing"
    )
    p.add_argument("--json", action="store_true", help="print the checks as JSON")
    p.set_defaults(func=run)
