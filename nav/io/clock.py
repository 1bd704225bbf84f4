"""Clocks for the I/O layer: every adapter exposes ``now_s()``; these are the two kinds.

A simulator in lock-step owns its time (``SimClock`` reads it); a real robot runs on the wall clock
(``WallClock``, monotonic, so NTP jumps do not reorder messages).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    def now_s(self) -> float: ...


class SimClock:
    """Simulated time, read from the simulator (lock-step: it only advances when commanded)."""

    def __init__(self, read_time_s: Callable[[], float]) -> None:
        self._read = read_time_s

    def now_s(self) -> float:
        return float(self._read())


class WallClock:
    """Monotonic wall time in seconds since construction."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0
