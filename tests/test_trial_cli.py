"""``ards trial`` and ``ards campaign``: help, and one-line refusals of bad input."""

from __future__ import annotations

from pathlib import Path

import pytest
from ards.cli import run


@pytest.mark.parametrize("command", ["trial", "campaign"])
def test_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        run([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--json" in out and "--seed" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["trial", "--scenario", "nope"], "--scenario 'nope': one of fresh,"),
        (["trial", "--seed", "-3"], "--seed -3: must be >= 0"),
        (["trial", "--config", "/does/not/exist.toml"], "does not exist"),
        (["campaign", "--trials", "0"], "--trials 0: must be >= 1"),
        (["campaign", "--jobs", "0"], "--jobs 0: must be >= 1"),
    ],
)
def test_bad_input_is_one_line(argv: list[str], message: str, capsys) -> None:
    assert run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_bad_config_names_the_field(tmp_path: Path, capsys) -> None:
    f = tmp_path / "w.toml"
    f.write_text("[palpation]\nforce_limit_n = -1\n")
    assert run(["trial", "--config", str(f)]) == 2
    assert "palpation.force_limit_n = -1" in capsys.readouterr().err
    assert run(["campaign", "--config", str(f), "--out", str(tmp_path / "c")]) == 2
