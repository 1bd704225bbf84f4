"""The stack's components, their config records and the model builders, imported in one place.

Importing them loads CasADi (:mod:`nav.mpc`, :mod:`training.casadi_model`) and torch
(:mod:`training`), seconds that ``nav run`` spends only after it has checked its inputs and said
it is loading the model: :mod:`nav.config` and :mod:`nav.loop.stack` import this module inside the
functions that need it.
"""

from __future__ import annotations

from nav.mpc import MPC, MPCConfig
from nav.perception import Perception, PerceptionConfig
from nav.planner import HybridAStar, PlannerConfig
from training.casadi_model import nominal_casadi, residual_casadi
from training.checkpoint import CheckpointError, load_nominal, read_checkpoint_info
from training.residual import OnlineResidual, ResidualConfig, Weighting

__all__ = [
    "MPC",
    "CheckpointError",
    "HybridAStar",
    "MPCConfig",
    "OnlineResidual",
    "Perception",
    "PerceptionConfig",
    "PlannerConfig",
    "ResidualConfig",
    "Weighting",
    "load_nominal",
    "nominal_casadi",
    "read_checkpoint_info",
    "residual_casadi",
]
