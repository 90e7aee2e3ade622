"""Shared fixtures: where the C++ build lives, unique channel suffixes, the loopback LCM URL."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
UDPM_URL = "udpm://239.255.76.67:7667?ttl=0"


@pytest.fixture(scope="session")
def build_dir() -> Path:
    path = Path(os.environ.get("ARDS_BUILD_DIR", REPO / "build" / "py"))
    if not (path / "CMakeCache.txt").exists():
        pytest.fail(f"no C++ build at {path}: run `make build` (or set ARDS_BUILD_DIR)")
    return path


@pytest.fixture
def suffix() -> str:
    """A channel suffix unique to this test, so parallel runs on udpm never cross-talk."""
    return f"_t{uuid.uuid4().hex[:10]}"


@pytest.fixture(scope="session")
def udpm_url() -> str:
    return UDPM_URL


@pytest.fixture(scope="session")
def venv_bin() -> Path:
    import sys

    return Path(sys.executable).parent


@pytest.fixture(autouse=True)
def _handler_errors_fail_the_test(request: pytest.FixtureRequest, monkeypatch) -> object:
    """A ``Bus`` logs a handler's exception and goes on (a process must not die of it); in a
    test it is a failure, as it was when the bus raised it, unless the test is marked
    ``handler_errors`` (it provokes them)."""
    from ards.lcm_bus import Bus

    errors: list[tuple[str, Exception]] = []
    init = Bus.__init__

    def init_recording(self: Bus, *args: object, **kwargs: object) -> None:
        init(self, *args, **kwargs)
        self.handler_error_hooks.append(lambda sub, exc: errors.append((sub.channel, exc)))

    monkeypatch.setattr(Bus, "__init__", init_recording)
    yield
    if errors and request.node.get_closest_marker("handler_errors") is None:
        channel, exc = errors[0]
        pytest.fail(f"{len(errors)} handler error(s); the first on {channel}: {exc!r}")
