"""Counts in words that agree in number: ``counted(1, "trajectory")`` is ``"1 trajectory"``."""

from __future__ import annotations

# plurals that are not singular + "s"
_IRREGULAR = {"trajectory": "trajectories", "entry": "entries", "copy": "copies"}


def counted(n: int, singular: str, plural: str | None = None) -> str:
    """``"1 trajectory"``, ``"2 trajectories"``, ``"0 steps"``."""
    if n == 1:
        return f"1 {singular}"
    return f"{n} {plural or _IRREGULAR.get(singular) or singular + 's'}"
