"""The Java classes of the LCM types (``ards_msgs.jar``, built where a JDK is found) and the
lcm wheel's own ``lcm.jar``: what lcm-spy and other Java LCM tools need on their classpath."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import lcm


def types_jar() -> Path | None:
    """``ards_msgs.jar`` beside the generated Python types, or None where it was not built."""
    p = Path(str(resources.files("ards_msgs").joinpath("ards_msgs.jar")))
    return p if p.is_file() else None


def lcm_jar() -> Path:
    return Path(lcm.__file__).resolve().parent.parent / "share" / "java" / "lcm.jar"


NO_JAR = (
    "ards_msgs.jar was not built (no JDK at build time): install one "
    "(ARDS_SETUP_EXTRAS=java bash scripts/setup.sh, i.e. default-jdk-headless) and run make build"
)
