"""Every subcommand has --help; bad input exits non-zero with one line."""

from __future__ import annotations

import importlib
import subprocess
import sys
from typing import Any

import pytest
from ards.cli import SUBCOMMANDS, build_parser, run


def subcommand_names() -> list[str]:
    parser = build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(action.choices)


def test_every_listed_module_registers_a_command() -> None:
    assert len(subcommand_names()) >= len(SUBCOMMANDS)


@pytest.mark.parametrize("name", subcommand_names())
def test_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        run([name, "--help"])
    assert exc.value.code == 0
    assert "usage: ards" in capsys.readouterr().out


def test_console_script_and_bad_url() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "ards", "lcm-check", "--lcm-url", "bogus://"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot open LCM at 'bogus://'" in lines[0]


def test_doctor_json_runs() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "ards", "doctor", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode in (0, 1)
    assert '"name": "LCM types (ards_msgs)"' in out.stdout


@pytest.mark.parametrize(
    ("error", "detail"),
    [
        (
            ModuleNotFoundError("No module named 'cv2'", name="cv2"),
            "import ards.completion: it imports cv2, which is missing (No module named 'cv2')",
        ),
        (
            ModuleNotFoundError("No module named 'ards.completion'", name="ards.completion"),
            "ards.completion is not installed",
        ),
        (
            ImportError("libGL.so.1: cannot open shared object file"),
            "import ards.completion failed: ImportError: libGL.so.1: cannot open shared object",
        ),
    ],
)
def test_doctor_names_the_import_that_failed(
    monkeypatch: pytest.MonkeyPatch, error: Exception, detail: str
) -> None:
    from ards.cli import doctor

    real_import = importlib.import_module

    def import_module(name: str, package: str | None = None) -> Any:
        if name == "ards.completion":
            raise error
        return real_import(name, package)

    monkeypatch.setattr(doctor.importlib, "import_module", import_module)
    check = doctor.check_cnn_model()
    assert not check.ok and check.detail.startswith(detail)
    assert "not built yet" not in check.detail
