"""datagen's parallel schedule: costly (heightfield) trajectories first in each block, results in index order."""

from __future__ import annotations

import dataclasses

from datagen import generate as gen_mod
from datagen.config import DatagenConfig
from datagen.rollout import generate_trajectory, trajectory_spec
from datagen.schedule import dispatch_block, dispatch_order


def _cfg(n: int) -> DatagenConfig:
    base = DatagenConfig(trajectories=n, steps=20, seed=11)
    # every third trajectory or so on the heightfield, so each block has some of both
    return dataclasses.replace(base, randomisation=dataclasses.replace(base.randomisation, terrain_weights=(0.6, 0.4)))


def test_dispatch_order_is_a_permutation_with_costly_first_in_each_block() -> None:
    cfg = _cfg(23)
    block = 8
    order = dispatch_order(cfg, block)
    assert sorted(order) == list(range(cfg.trajectories))
    bumpy = {i for i in range(cfg.trajectories) if trajectory_spec(cfg, i).terrain == "bumpy"}
    assert bumpy and len(bumpy) < cfg.trajectories
    for start in range(0, cfg.trajectories, block):
        part = order[start : start + block]
        assert sorted(part) == list(range(start, min(start + block, cfg.trajectories)))  # blocks stay in place
        flags = [i in bumpy for i in part]
        assert flags == sorted(flags, reverse=True), part  # every costly one before every flat one
        assert [i for i in part if i not in bumpy] == sorted(i for i in part if i not in bumpy)
    assert dispatch_block(2) == 16 and dispatch_block(0) == 8


def test_parallel_pool_yields_in_index_order_whatever_the_dispatch() -> None:
    """The pool hands work out in dispatch order (two worker processes), the writer still gets index order,
    and each trajectory is the one a single process computes."""
    cfg = _cfg(7)
    order = dispatch_order(cfg, dispatch_block(2))
    assert order != sorted(order)  # this config does reorder
    got = list(gen_mod.iter_results(cfg, workers=2))
    assert [r.index for r in got] == list(range(cfg.trajectories))
    for r in got[:2]:
        one = generate_trajectory(cfg, r.index)
        assert r.trajectory is not None and one.trajectory is not None
        assert r.trajectory.input.tobytes() == one.trajectory.input.tobytes()
