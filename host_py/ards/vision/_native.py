"""The compiled vision core, imported in one place with the error that says how to get it (the
Raspberry Pi profile builds without it: ``ards.vision.config`` and ``ards.vision.result`` work
there, the modules that compute do not)."""

from __future__ import annotations

try:
    from ards import _host
except ImportError as exc:  # the Raspberry Pi profile builds without the C++ vision core
    raise ImportError(
        f"ards.vision needs the C++ module ards._host, which is not built here ({exc}); "
        "build with ARDS_WITH_HOST_CPP=ON (the default)"
    ) from exc

__all__ = ["_host"]
