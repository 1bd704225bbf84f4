"""Stand-in CasADi MLPs with the training package's Function signatures (tests only).

``f_omega(z) -> omega_next`` (tanh MLP 64-32-16, weights baked in) and ``e_omega(z, w) -> e``
(tanh MLP 32-16 whose weights are the flat parameter vector ``w``), as in INTERFACES.md
"training". The MPC depends only on these signatures; the real ones come from
``training.casadi_model.nominal_casadi`` / ``residual_casadi``.

The stand-in nominal model is the kinematic rigid-wheel trailer (omega = v sin(theta) / l_hr in
spirit) plus a small random tanh MLP, so closed loops with it behave physically.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from nav.mpc.config import MPCConfig
from nav.mpc.solver import MPC
from training.features import FRAME_DIM, FTHETA, FV
from twin.params import SystemParams


def _mlp(x, layers):
    for W, b in layers[:-1]:
        x = ca.tanh(ca.mtimes(W, x) + b)
    W, b = layers[-1]
    return ca.mtimes(W, x) + b


def _random_layers(n_in: int, hidden: Sequence[int], rng: np.random.Generator, scale: float):
    sizes = [n_in, *hidden, 1]
    return [
        (rng.normal(0.0, scale / np.sqrt(a), (b, a)), rng.normal(0.0, 0.1, (b, 1)))
        for a, b in zip(sizes[:-1], sizes[1:], strict=True)
    ]


def standin_nominal(
    n_f: int, l_total_m: float, hidden: Sequence[int] = (64, 32, 16), seed: int = 0, mlp_gain: float = 0.02
) -> ca.Function:
    """f_omega(z) = kinematic trailer yaw rate + mlp_gain * random tanh MLP (SX, weights baked in).

    Kinematic part: a trailer pulled at distance l_total_m behind the rear axle turns at
    omega = v sin(theta) / l_total (towed-point kinematics), taken at the latest frame.
    """
    nz = FRAME_DIM * (n_f + 1)
    z = ca.SX.sym("z", nz)
    last = FRAME_DIM * n_f
    theta, v = z[last + FTHETA], z[last + FV]
    layers = _random_layers(nz, hidden, np.random.default_rng(seed), 1.0)
    omega = v * ca.sin(theta) / l_total_m + mlp_gain * _mlp(z, layers)
    return ca.Function("f_omega", [z], [omega], ["z"], ["omega_next"])


def residual_layout(n_in: int, hidden: Sequence[int] = (32, 16)) -> list[tuple[tuple[int, int], int]]:
    sizes = [n_in, *hidden, 1]
    return [((b, a), b) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]


def standin_residual(n_f: int, hidden: Sequence[int] = (32, 16)) -> tuple[ca.Function, int]:
    """(e_omega(z, w), n_w): tanh MLP with its weights unpacked from the flat vector w."""
    nz = FRAME_DIM * (n_f + 1)
    layout = residual_layout(nz, hidden)
    n_w = sum(s[0] * s[1] + nb for s, nb in layout)
    z = ca.SX.sym("z", nz)
    w = ca.SX.sym("w", n_w)
    layers, i = [], 0
    for (rows, cols), nb in layout:
        W = ca.reshape(w[i : i + rows * cols], rows, cols)
        i += rows * cols
        b = w[i : i + nb]
        i += nb
        layers.append((W, b))
    return ca.Function("e_omega", [z, w], [_mlp(z, layers)], ["z", "w"], ["e"]), n_w


def random_residual_weights(n_w: int, seed: int = 1, scale: float = 0.05) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, scale, n_w)


def bench_params() -> SystemParams:
    """The platform trolley's parameter record, read from the compiled MJCF."""
    from twin.params import system_params

    return system_params("platform_trolley")


def standin_mpc(
    params: SystemParams | None = None, cfg: MPCConfig | None = None, seed: int = 0, glue: str | None = None
) -> tuple[MPC, np.ndarray]:
    """An MPC on the stand-in MLPs and a residual weight vector (``glue``: MPC's, None = TRAILER_TWIN_MPC)."""
    params = params or bench_params()
    cfg = cfg or MPCConfig()
    f = standin_nominal(cfg.n_f, params.l_fh_m + params.l_hr_m, seed=seed)
    e, n_w = standin_residual(cfg.n_f)
    return MPC(params, f, e, n_w, cfg, glue=glue), random_residual_weights(n_w, seed=seed + 1)
