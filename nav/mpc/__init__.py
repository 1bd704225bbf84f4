"""The paper's MPC (Sec. V, eq. 7-10): hybrid model with lifted history, RTI with a condensed QP.

Modules (acados ``race_cars`` split): ``config`` (settings with reasons), ``model`` (symbolic lifted
model), ``ocp`` (stage functions mapped over the horizon), ``codegen`` (compile once, cache on disk),
``qp`` (condensing + dense QP, the numpy path), ``native`` (the same condensing in C, ``condense.c``;
``TRAILER_TWIN_MPC=auto|c|python``), ``solver`` (the real-time iteration, warm start, fallback).
The solve-time benchmark is ``benchmarks.mpc_bench``.
"""

from nav.mpc.config import MPCConfig, MPCMode
from nav.mpc.solver import MPC, MPCSolution

__all__ = ["MPC", "MPCConfig", "MPCMode", "MPCSolution"]
