"""ARDS: the Autonomous Robotic Drilling System (supervisor, sensing chain, vision, runtimes)."""

from __future__ import annotations

__version__ = "0.1.0"
