"""What the supervisor's activities are: generators that command the arm and yield while they
wait (``supervisor.py`` resumes them), and the error that ends one as a safety trip."""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from typing import Any

Activity = Generator[None, None, Any]
RateFn = Callable[[], Sequence[float]]


class ActivityError(RuntimeError):
    """An activity cannot go on (a device did not answer in time, a move did not arrive)."""
