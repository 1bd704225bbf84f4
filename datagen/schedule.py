"""The order in which parallel datagen workers (local processes or Ray tasks) take trajectories.

Only the schedule: every trajectory is a pure function of (config, index) (:mod:`datagen.rollout`) and
results are written in index order, so the dataset's bits do not depend on it.
"""

from __future__ import annotations

from .config import DatagenConfig
from .rollout import trajectory_spec

# Trajectories on the heightfield cost several times the physics of a flat-floor one (hfield
# collision and a Newton solve over more, changing contacts: docs/benchmarks.md): they are handed out
# first in their block, so no worker is left alone with one at the end of a block while the others idle
_COSTLY_TERRAINS = frozenset({"bumpy"})


def dispatch_block(workers: int) -> int:
    """How many consecutive trajectories :func:`dispatch_order` reorders, and how many results a parallel
    run submits ahead of the one it writes next (the driver's memory bound): 8 per worker."""
    return 8 * max(1, int(workers))


def dispatch_order(cfg: DatagenConfig, block: int) -> list[int]:
    """The order in which parallel workers take the trajectories: index order in blocks of ``block``,
    the costly ones (heightfield terrain) first within each block. Only the schedule changes: every
    trajectory is a pure function of (config, index) and results are written in index order."""
    n = cfg.trajectories
    order: list[int] = []
    for start in range(0, n, block):
        ids = range(start, min(start + block, n))
        costly = [i for i in ids if trajectory_spec(cfg, i).terrain in _COSTLY_TERRAINS]
        rest = sorted(set(ids) - set(costly))
        order += costly + rest
    return order


__all__ = ["dispatch_block", "dispatch_order"]
