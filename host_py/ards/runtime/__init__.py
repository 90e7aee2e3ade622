"""Runtimes that host the supervisor: the lockstep simulation runtime and the log recorder."""

from __future__ import annotations
