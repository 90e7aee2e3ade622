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
