"""Residual kinematics e (paper eq. 5), its online trainer, and the eq. 8 weighting.

``e_omega(z_k)`` is a small MLP (hidden 32-16, tanh; Sec. VI-B) on the nominal ``f_omega``'s feature
vector (normalised with the nominal model's statistics), trained online on the latest ``n_t`` ticks
to correct the nominal's error. Its loss is the MSE of omega_zeta rolled out by f + e over
``loss_horizon`` ticks (Alg. 1 applied to the residual, exact backprop: :func:`rolling_loss_grad`)
plus a weight decay toward e = 0: in a rollout the IMU noise enters once, not per step, so only the
error that persists over several ticks pays off (``loss_horizon = 1`` is the one-step loss).

Weighted combination (eq. 7, eq. 8)::

    omega_{k+1} = f_omega(z_k) + lambda_e(k) e_omega(z_k),   lambda_e(k) = s_e max(1 - k / n_c, 0)
    s_e = 1  iff  sigma_fe / sigma_f < epsilon

with sigma_f, sigma_fe, sigma_w the rolling MSE of omega_zeta over the last ``n_e`` ticks of f, f + e
and the weighted model; f + e is rolled with the residual as it was before it saw any of those
ticks (prequential: judged out of sample). ``weighting = "adaptive"`` (our rule beside eq. 8) sets
lambda_e(k) per step to the clipped least-squares weight ``clip(-S_dD(k) / S_DD(k), 0, 1)`` of
f + lambda e on the latest complete N-step windows, each rolled with the residual of its start,
their sums forgotten with time constant ``tau_k = max(20, 4 k)`` ticks (:func:`adaptive_lambda`,
:func:`adaptive_memory`). The derivation and the measurements behind these choices are in
docs/training.md ("Online residual", "The adaptive weighting: measurements").

Weight vector ``w`` (what :func:`training.casadi_model.residual_casadi` takes as a parameter):
for each layer in order, ``W`` (out x in) flattened row-major, then ``b`` (out); see
:func:`residual_layout`. With ``n_f = 3`` (``n_in = 16``) and hidden (32, 16): ``n_w = 1089``.
"""

from __future__ import annotations

import enum
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from training.features import FDELTA, FOMEGA, FRAME_DIM, FTHETA, FV, frame_features
from training.model import MLP, NominalModel, NumpyParams, mlp_numpy
from training.rollout import rollout_frames_numpy
from ttutil.fields import param
from ttutil.registry import load_config
from twin import paper
from twin.paper import PAPER_HORIZON, Horizon, HorizonView

RESIDUAL_HIDDEN: tuple[int, ...] = (32, 16)  # paper Sec. VI-B


class Weighting(enum.StrEnum):
    """How e enters the prediction f + lambda_e(k) e (eq. 7d); config files use the value."""

    EQ8 = "eq8"  # the paper's fixed ramp with the s_e switch
    ADAPTIVE = "adaptive"  # per-step lambda_e(k) from the residual's measured k-step error


class AdaptiveEval(enum.StrEnum):
    """Which residual the adaptive weighting rolls each window with."""

    PREQUENTIAL = "prequential"  # the one the MPC had at the window's start (out of sample)
    CURRENT = "current"  # the current one (in sample: the windows are in its training window)


@dataclass(frozen=True)
class ResidualConfig(HorizonView):
    """Online residual settings; defaults are the paper's (Sec. VI-B) where it gives them, our
    choices otherwise (tuned on the twin's generalization course and the analytic drift test,
    within the 5 ms per-tick budget; docs/training.md)."""

    n_t: int = param(paper.N_T, "training window (paper)", unit="ticks", lo=1)
    n_e: int = param(paper.N_E, "evaluation window of sigma_f, sigma_fe, sigma_w (paper)", unit="ticks", lo=1)
    epsilon: float = param(paper.EPSILON, "s_e threshold on sigma_fe / sigma_f (eq. 8, paper)", lo=0.0)
    # in a run the MPC's record (nav.config.resolve_config hands both the same one)
    horizon: Horizon = param(PAPER_HORIZON, "N (length of lambdas()) and n_c (eq. 8 cut-off), shared with the MPC")
    hidden: tuple[int, ...] = param(RESIDUAL_HIDDEN, "hidden layer sizes of e_omega (paper: 32-16, tanh)")
    # fast enough to track a drift in ~50 ticks
    lr: float = param(3e-3, "Adam learning rate, state kept across ticks", lo=0.0)
    steps_per_update: int = param(3, "gradient steps per 10 Hz tick (0: never train; e stays 0)", lo=0)
    # the first third of n_c, where lambda_e >= 2/3; 10-15 were no better and 2-3x dearer
    loss_horizon: int = param(5, "h: rolling-loss ticks (1 = the one-step teacher-forced loss)", unit="ticks", lo=1)
    max_windows: int = param(16, "rollout windows per gradient step (strided over n_t, rotating)", lo=1)
    weight_decay: float = param(1e-2, "L2 toward the initial weights (zero output layer: toward e = 0)", lo=0.0)
    # the raw iterate chases the latest window's noise; 20 ticks still follow a change of trailer in ~2 s
    average: float = param(
        0.95,
        "Polyak average of the Adam iterates that predicts (time constant 1 / (1 - average)); 0 = raw",
        lo=0.0,
        hi=1.0,
    )
    seed: int = param(0, "initial-weight seed of e_omega")
    weighting: Weighting = param(Weighting.EQ8, "eq8 (the paper's ramp and s_e switch) or adaptive (per-step lambda)")
    # the experiments score both from one residual; an eq. 8 stack pays nothing for them
    track_adaptive: bool = param(False, "compute the adaptive weights also under weighting = eq8")
    adaptive_windows: int = param(1, "adaptive: complete N-step windows rolled out per tick", lo=1)
    adaptive_stride: int = param(1, "adaptive: ticks between the windows' ends", unit="ticks", lo=1)
    adaptive_memory_ticks: float = param(
        20.0, "adaptive: least forgetting time constant of the k-step sums", unit="ticks", lo=1.0
    )
    # windows that start j ticks apart share k - j of their k steps: tau_k = 4 k keeps about four
    # independent k-step errors from k = 5 on
    adaptive_memory_per_step: float = param(
        4.0, "adaptive: tau_k = max(adaptive_memory_ticks, this * k); 0 = the same memory at every step", lo=0.0
    )
    adaptive_eval: AdaptiveEval = param(
        AdaptiveEval.PREQUENTIAL,
        "adaptive: roll each window with the residual of its start (prequential) or the current one",
    )
    adaptive_min_windows: int = param(15, "adaptive: lambda_e stays 0 (trust the nominal) for this many windows", lo=1)

    def __post_init__(self) -> None:
        for name, kind in (("weighting", Weighting), ("adaptive_eval", AdaptiveEval)):
            v = getattr(self, name)
            if not isinstance(v, kind):
                if v not in set(kind):
                    raise ValueError(f"{name} must be one of {', '.join(kind)}, got {v!r}")
                object.__setattr__(self, name, kind(v))
        if not isinstance(self.horizon, Horizon):
            raise ValueError(f"horizon must be a twin.paper.Horizon, got {self.horizon!r}")
        if self.n_t < 1 or self.n_e < 1 or self.steps_per_update < 0:
            raise ValueError("n_t, n_e must be >= 1 and steps_per_update >= 0")
        if not self.epsilon > 0.0 or not self.lr > 0.0:
            raise ValueError("epsilon and lr must be positive")
        if self.loss_horizon < 1 or self.max_windows < 1 or not self.weight_decay >= 0.0:
            raise ValueError("loss_horizon and max_windows must be >= 1 and weight_decay >= 0")
        if not 0.0 <= self.average < 1.0:
            raise ValueError(f"average must be in [0, 1), got {self.average}")
        if (
            not self.adaptive_memory_ticks >= 1.0
            or not self.adaptive_memory_per_step >= 0.0
            or self.adaptive_min_windows < 1
            or self.adaptive_windows < 1
            or self.adaptive_stride < 1
        ):
            raise ValueError(
                "adaptive_memory_ticks must be >= 1, adaptive_memory_per_step >= 0; adaptive_windows, adaptive_stride "
                "and adaptive_min_windows >= 1"
            )


# The registry of residual weightings: each one's default config (``load("adaptive", lr=1e-3)``).
WEIGHTINGS: dict[Weighting, Callable[[], ResidualConfig]] = {
    Weighting.EQ8: ResidualConfig,
    Weighting.ADAPTIVE: lambda: ResidualConfig(weighting=Weighting.ADAPTIVE),
}


def load(name: str | Weighting, **overrides: Any) -> ResidualConfig:
    """The default config of weighting ``name`` (the enum or its value) with ``overrides`` replaced."""
    return load_config(WEIGHTINGS, name, "residual weighting", **overrides)


def lambda_e(k: int | float, s_e: int | float, n_c: int | float) -> float:
    """Eq. 8: ``lambda_e(k) = s_e * max(1 - k / n_c, 0)``."""
    return float(s_e) * max(1.0 - float(k) / float(n_c), 0.0)


def s_e_rule(sigma_f: float, sigma_fe: float, epsilon: float = paper.EPSILON) -> int:
    """Eq. 8 switch: ``s_e = 1`` iff ``sigma_fe / sigma_f < epsilon`` (0 when sigma_f is 0 or NaN)."""
    if not (sigma_f > 0.0) or not np.isfinite(sigma_fe):
        return 0
    return int(sigma_fe / sigma_f < epsilon)


def lambda_schedule(s_e: int | float, n_c: int, n: int) -> np.ndarray:
    """``[lambda_e(0), ..., lambda_e(n - 1)]`` (eq. 8), the weights of the N model constraints.

    The one implementation of eq. 8: the MPC (``nav.mpc.MPCConfig.lambda_e``), the residual's
    sigma_w and the experiments' weighted rollouts all call it."""
    return np.array([lambda_e(k, s_e, n_c) for k in range(n)], dtype=np.float64)


def adaptive_lambda(s_dD: np.ndarray, s_DD: np.ndarray) -> np.ndarray:
    """Per-step lambda ``clip(-S_dD / S_DD, 0, 1)`` from the remembered sums: the least-squares lambda of
    ``omega_f + lambda (omega_fe - omega_f)`` against the measured omega (0 where S_DD = 0, the
    residual contributed nothing). See the module docstring."""
    s_dD = np.asarray(s_dD, dtype=np.float64)
    s_DD = np.asarray(s_DD, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(s_DD > 0.0, -s_dD / np.where(s_DD > 0.0, s_DD, 1.0), 0.0)
    return np.clip(np.nan_to_num(lam, nan=0.0), 0.0, 1.0)


def adaptive_memory(n: int, memory_ticks: float, per_step: float = 0.0) -> np.ndarray:
    """Forgetting time constant ``tau_k = max(memory_ticks, per_step * k)`` of step k's sums, k = 1..n ``(n,)``."""
    return np.maximum(float(memory_ticks), float(per_step) * np.arange(1, int(n) + 1, dtype=np.float64))


def residual_layout(n_in: int, hidden: Sequence[int] = RESIDUAL_HIDDEN) -> list[tuple[str, tuple[int, ...], int]]:
    """``[(name, shape, offset), ...]`` of the flat weight vector w: per layer W (row-major), b."""
    sizes = [int(n_in), *[int(h) for h in hidden], 1]
    out: list[tuple[str, tuple[int, ...], int]] = []
    off = 0
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        out.append((f"layer{i}_W", (b, a), off))
        off += a * b
        out.append((f"layer{i}_b", (b,), off))
        off += b
    return out


def residual_n_w(n_in: int, hidden: Sequence[int] = RESIDUAL_HIDDEN) -> int:
    """Length of the flat residual weight vector w."""
    name, shape, off = residual_layout(n_in, hidden)[-1]
    return off + int(np.prod(shape))


class ResidualNet(nn.Module):
    """``e_omega(z) = out_scale * mlp((z - z_mean) / z_std)``; output layer starts at zero (e = 0)."""

    # buffers (register_buffer in __init__)
    z_mean: torch.Tensor
    z_std: torch.Tensor

    def __init__(
        self,
        n_in: int,
        hidden: Sequence[int],
        z_mean: np.ndarray,
        z_std: np.ndarray,
        out_scale: float,
        seed: int = 0,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__()
        self.n_in = int(n_in)
        self.hidden = tuple(int(h) for h in hidden)
        self.out_scale = float(out_scale)
        self.register_buffer("z_mean", torch.as_tensor(np.asarray(z_mean, dtype=np.float64), dtype=dtype))
        self.register_buffer("z_std", torch.as_tensor(np.asarray(z_std, dtype=np.float64), dtype=dtype))
        gen_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        self.mlp = MLP(self.n_in, self.hidden, dtype=dtype)
        torch.random.set_rng_state(gen_state)
        with torch.no_grad():
            self.mlp.linears[-1].weight.zero_()
            self.mlp.linears[-1].bias.zero_()
        self._np_mean = np.asarray(z_mean, dtype=np.float64).copy()
        self._np_std = np.asarray(z_std, dtype=np.float64).copy()

    @classmethod
    def for_model(cls, model: NominalModel, cfg: ResidualConfig = ResidualConfig()) -> ResidualNet:
        p = model.numpy_params()
        return cls(model.n_in, cfg.hidden, p["z_mean"], p["z_std"], p["out_std"], seed=cfg.seed)

    @property
    def n_w(self) -> int:
        return residual_n_w(self.n_in, self.hidden)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.out_scale * self.mlp((z - self.z_mean) / self.z_std)

    def weights_flat(self) -> np.ndarray:
        """The flat weight vector w (layout: :func:`residual_layout`)."""
        parts = []
        for w, b in self.mlp.numpy_layers():
            parts += [w.reshape(-1), b]  # numpy reshape is row-major
        return np.concatenate(parts)

    def load_flat(self, w: np.ndarray) -> None:
        w = np.asarray(w, dtype=np.float64)
        if w.shape != (self.n_w,):
            raise ValueError(f"weight vector must have shape ({self.n_w},), got {w.shape}")
        params = [p for layer in self.mlp.linears for p in (layer.weight, layer.bias)]
        with torch.no_grad():
            for (_name, shape, off), p in zip(residual_layout(self.n_in, self.hidden), params, strict=True):
                p.copy_(torch.from_numpy(w[off : off + int(np.prod(shape))].reshape(shape)))

    def numpy_fn(self):
        """A frozen numpy ``z (B, n_in) -> e (B,)`` with the current weights."""
        layers = self.mlp.numpy_layers()
        mean, std, scale = self._np_mean, self._np_std, self.out_scale
        return lambda z: scale * mlp_numpy(layers, (np.asarray(z, dtype=np.float64) - mean) / std)


def _mlp_forward(x: np.ndarray, layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, list[np.ndarray]]:
    """tanh MLP with a linear output layer: the output and the input of every layer (for backprop)."""
    acts = [x]
    a = x
    for i, (w, b) in enumerate(layers):
        a = a @ w.T + b
        if i < len(layers) - 1:
            a = np.tanh(a)
            acts.append(a)
    return a, acts


def _mlp_backward(
    d: np.ndarray,
    layers: Sequence[tuple[np.ndarray, np.ndarray]],
    acts: list[np.ndarray],
    grads: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    input_grad: bool = True,
) -> np.ndarray | None:
    """Backpropagate d = dL/d(output) through :func:`_mlp_forward`'s MLP. Adds the weight gradients
    into ``grads`` when given; returns dL/d(input) (None when ``input_grad`` is False)."""
    for i in range(len(layers) - 1, -1, -1):
        if grads is not None:
            gw, gb = grads[i]
            gw += d.T @ acts[i]
            gb += d.sum(axis=0)
        if i > 0:
            d = (d @ layers[i][0]) * (1.0 - acts[i] ** 2)  # through tanh
    return d @ layers[0][0] if input_grad else None


class FlatMLPAdam:
    """Adam on the flat weight vector of a tanh MLP, with hand-written backprop (numpy, float64).

    The online residual takes a few full-batch steps on <= 200 pairs every tick; at that size
    torch's per-op dispatch dominates, so this is ~5x cheaper per step. It computes exactly what
    ``torch.optim.Adam`` (default betas/eps, no weight decay) does on ``mean((mlp(x) - y)^2)``
    (tested against torch).
    """

    def __init__(
        self,
        n_in: int,
        hidden: Sequence[int],
        w0: np.ndarray,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.layout = residual_layout(n_in, hidden)
        self.w = np.array(w0, dtype=np.float64)
        self.g = np.zeros_like(self.w)
        self.m = np.zeros_like(self.w)
        self.v = np.zeros_like(self.w)
        self.lr, (self.b1, self.b2), self.eps = float(lr), betas, float(eps)
        self.t = 0
        # views into w and g, per layer (W (out, in), b (out,))
        self._wv = [self._views(self.w, i) for i in range(len(self.layout) // 2)]
        self._gv = [self._views(self.g, i) for i in range(len(self.layout) // 2)]

    def _views(self, vec: np.ndarray, layer: int) -> tuple[np.ndarray, np.ndarray]:
        (_, ws, wo), (_, bs, bo) = self.layout[2 * layer], self.layout[2 * layer + 1]
        return vec[wo : wo + ws[0] * ws[1]].reshape(ws), vec[bo : bo + bs[0]]

    def loss_grad(self, x: np.ndarray, y: np.ndarray) -> float:
        """Fill ``self.g`` with d/dw mean((mlp(x) - y)^2); returns the loss."""
        out, acts = _mlp_forward(x, self._wv)
        err = out[:, 0] - y
        self.g[...] = 0.0
        _mlp_backward((2.0 / y.shape[0]) * err[:, None], self._wv, acts, self._gv, input_grad=False)
        return float(np.mean(err**2))

    def step(self, x: np.ndarray, y: np.ndarray) -> float:
        loss = self.loss_grad(x, y)
        self.apply_grad()
        return loss

    def apply_grad(self) -> None:
        """One Adam update of ``w`` with the gradient now in ``self.g``."""
        self.t += 1
        self.m *= self.b1
        self.m += (1.0 - self.b1) * self.g
        self.v *= self.b2
        self.v += (1.0 - self.b2) * self.g**2
        m_hat = self.m / (1.0 - self.b1**self.t)
        denom = np.sqrt(self.v / (1.0 - self.b2**self.t)) + self.eps
        self.w -= self.lr * m_hat / denom


def rolling_loss_grad(
    nominal: NumpyParams,
    n_f: int,
    dt_s: float,
    wheelbase_m: float,
    predict_increment: bool,
    layers: Sequence[tuple[np.ndarray, np.ndarray]],
    grads: Sequence[tuple[np.ndarray, np.ndarray]],
    z_mean: np.ndarray,
    z_std: np.ndarray,
    out_scale: float,
    hist: np.ndarray,
    future_u: np.ndarray,
    target: np.ndarray,
) -> float:
    """Rolling (Alg. 1) loss of f + e over h ticks and its exact gradient w.r.t. e's weights.

    ``loss = mean_{b,k} (omega_hat_{b,k} - target_{b,k})^2 / out_scale^2`` where omega_hat is the
    rollout of :func:`training.rollout.rollout_frames_numpy` with ``lambdas = 1`` (eq. 4 theta row,
    predictions fed back into z). Backprop runs through both MLPs and the theta recursion; the
    nominal's weights are constants. ``layers`` are e's (W, b) in normalised units (output times
    ``out_scale`` is e); the gradient is written into ``grads`` (same shapes, e.g. the views of
    :class:`FlatMLPAdam`). hist ``(B, n_f+1, 4)``, future_u ``(B, h-1, 2)``, target ``(B, h)``.
    """
    batch, h = target.shape
    n_hist = n_f + 1
    win = np.empty((batch, n_hist + h, FRAME_DIM))
    win[:, :n_hist] = hist
    win[:, n_hist : n_hist + h - 1, FV] = future_u[..., 0]
    win[:, n_hist : n_hist + h - 1, FDELTA] = future_u[..., 1]
    f_layers = nominal["layers"]
    fz_mean, fz_std, f_mean, f_std = nominal["z_mean"], nominal["z_std"], nominal["out_mean"], nominal["out_std"]
    i_omega = FRAME_DIM * n_f + FOMEGA
    u_win = win[:, n_f : n_f + h]
    dpsi = u_win[..., FV] * np.tan(u_win[..., FDELTA]) * (dt_s / wheelbase_m)  # eq. 4 psi row, known inputs
    acts_f, acts_e = [], []
    for k in range(h):  # forward
        z = win[:, k : k + n_hist].reshape(batch, -1)
        out_f, af = _mlp_forward((z - fz_mean) / fz_std, f_layers)
        omega_next = f_mean + f_std * out_f[:, 0]
        if predict_increment:
            omega_next = omega_next + z[:, i_omega]
        out_e, ae = _mlp_forward((z - z_mean) / z_std, layers)
        prev = win[:, n_f + k]
        win[:, n_hist + k, FTHETA] = prev[:, FTHETA] + dpsi[:, k] - dt_s * prev[:, FOMEGA]  # eq. 4 theta
        win[:, n_hist + k, FOMEGA] = omega_next + out_scale * out_e[:, 0]
        acts_f.append(af)
        acts_e.append(ae)
    err = win[:, n_hist:, FOMEGA] - target
    loss = float(np.mean(err**2)) / out_scale**2
    g_theta = np.zeros((batch, n_hist + h))
    g_omega = np.zeros((batch, n_hist + h))
    g_omega[:, n_hist:] = (2.0 / (batch * h * out_scale**2)) * err
    for gw, gb in grads:
        gw[...] = 0.0
        gb[...] = 0.0
    for k in range(h - 1, -1, -1):  # backward through time
        j = n_hist + k  # the frame predicted at step k; all its downstream uses are already in
        g_theta[:, j - 1] += g_theta[:, j]
        g_omega[:, j - 1] -= dt_s * g_theta[:, j]
        g = g_omega[:, j]
        ae, af = acts_e[k], acts_f[k]
        dz = _mlp_backward((out_scale * g)[:, None], layers, ae, grads) / z_std
        dz += _mlp_backward((f_std * g)[:, None], f_layers, af) / fz_std
        if predict_increment:
            dz[:, i_omega] += g
        dz = dz.reshape(batch, n_hist, FRAME_DIM)
        g_theta[:, k : k + n_hist] += dz[..., FTHETA]
        g_omega[:, k : k + n_hist] += dz[..., FOMEGA]
    return loss


class OnlineResidual:
    """Online residual learner for one run (paper Sec. IV-B "Residual Kinematics", Sec. V-B).

    Per 10 Hz tick: ``observe(state, input)`` with the measured state and the input applied over
    the tick that starts there, then ``update()``. Read ``s_e``, ``sigma_*``, ``lambdas()``,
    ``weights_flat()`` for the MPC. Training runs in numpy (:class:`FlatMLPAdam`); ``net`` is the
    equivalent torch module (for torch rollouts and CasADi construction).
    """

    def __init__(self, model: NominalModel, cfg: ResidualConfig = ResidualConfig()) -> None:
        self.model = model
        self.cfg = cfg
        self._nominal = model.numpy_params()
        self._net = ResidualNet.for_model(model, cfg)
        self._opt = FlatMLPAdam(self._net.n_in, self._net.hidden, self._net.weights_flat(), cfg.lr)
        self._net_stale = False
        self._frames: deque[np.ndarray] = deque(maxlen=max(cfg.n_t, cfg.n_e, cfg.N) + model.n_f + 1)
        self._e_fn = self._net.numpy_fn()
        self._w0 = self._opt.w.copy()  # weight-decay anchor: the initial weights (e = 0)
        self._w_avg = self._opt.w.copy()  # the weights that predict (cfg.average): starts at w0 (e = 0)
        self._n_seen = 0  # frames observed in total (the deque saturates)
        # (frames seen when trained, residual fn): the prequential sigma_fe needs the residual as it
        # was before it saw the n_e evaluation ticks (at most n_e + 2 updates old)
        keep = cfg.n_e + 3
        if cfg.adaptive_eval is AdaptiveEval.PREQUENTIAL and (
            cfg.weighting is Weighting.ADAPTIVE or cfg.track_adaptive
        ):
            keep = max(keep, cfg.N + cfg.adaptive_stride * cfg.adaptive_windows + 3)
        self._snapshots: deque[tuple[int, object]] = deque([(0, self._e_fn)], maxlen=keep)
        # adaptive weighting: exponentially forgotten k-step sums (module docstring)
        self._ad_dD = np.zeros(cfg.N)
        self._ad_DD = np.zeros(cfg.N)
        self._ad_dd = np.zeros(cfg.N)
        self._ad_windows = 0
        self._ad_lam = np.zeros(cfg.N)
        self._ad_beta = 1.0 - 1.0 / adaptive_memory(cfg.N, cfg.adaptive_memory_ticks, cfg.adaptive_memory_per_step)
        self.s_e: int = 0
        self.sigma_f: float = float("nan")
        self.sigma_fe: float = float("nan")
        self.sigma_w: float = float("nan")
        self.n_updates = 0
        self.last_loss: float = float("nan")
        self.last_update_ms: float = float("nan")

    # ------------------------------------------------------------------ data
    @property
    def n_w(self) -> int:
        return self._net.n_w

    @property
    def net(self) -> ResidualNet:
        """The torch module with the current weights (synced on access)."""
        if self._net_stale:
            self._net.load_flat(self._w_avg)
            self._net_stale = False
        return self._net

    def _numpy_fn(self):
        layers = [tuple(a.copy() for a in self._opt._views(self._w_avg, i)) for i in range(len(self._opt._wv))]
        mean, std, scale = self._net._np_mean, self._net._np_std, self._net.out_scale
        return lambda z: scale * mlp_numpy(layers, (np.asarray(z, dtype=np.float64) - mean) / std)

    def reset(self) -> None:
        """Forget the data and start again from e = 0."""
        type(self).__init__(self, self.model, self.cfg)

    def observe(self, state: np.ndarray, inp: np.ndarray) -> None:
        """Append one tick: measured state ``(5,)`` at t_k and the input ``(2,)`` applied from t_k."""
        self._frames.append(frame_features(np.asarray(state, dtype=np.float64), np.asarray(inp, dtype=np.float64)))
        self._n_seen += 1

    def training_windows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rollout windows of the latest ``n_t`` ticks for the rolling loss.

        Returns ``(hist (W, n_f+1, 4), future_u (W, h-1, 2), target omega (W, h))`` with
        ``h = min(loss_horizon, available)``: window ``i`` starts from the measured frames
        ``i..i+n_f`` and its targets are the measured omega of the next h frames; every target lies
        in the latest n_t ticks. Empty (W = 0) until ``n_f + 2`` frames are in.
        """
        n_f = self.model.n_f
        frames = np.asarray(self._frames)[-(self.cfg.n_t + n_f + 1) :]
        h = min(self.cfg.loss_horizon, frames.shape[0] - n_f - 1)
        if h < 1:
            return np.zeros((0, n_f + 1, FRAME_DIM)), np.zeros((0, 0, 2)), np.zeros((0, 0))
        win = np.lib.stride_tricks.sliding_window_view(frames, (n_f + 1 + h, FRAME_DIM))[:, 0]
        return win[:, : n_f + 1], win[:, n_f + 1 : -1][..., [FV, FDELTA]], win[:, n_f + 1 :, FOMEGA]

    # ------------------------------------------------------------------ learning
    def update(self) -> None:
        """``steps_per_update`` Adam steps of the rolling loss on the latest n_t ticks, then sigmas, s_e."""
        t0 = time.perf_counter()
        if self.cfg.steps_per_update > 0:
            hist, fut_u, target = self.training_windows()
            n_win = hist.shape[0]
            if n_win > 0:
                # at most max_windows windows per step: a stride over the window, its offset
                # rotating tick by tick so every start is used
                stride = -(-n_win // self.cfg.max_windows)
                sel = slice((self.n_updates % stride), None, stride)
                hist, fut_u, target = hist[sel], fut_u[sel], target[sel]
                opt, net, wd = self._opt, self._net, self.cfg.weight_decay
                for _ in range(self.cfg.steps_per_update):
                    loss = rolling_loss_grad(
                        self._nominal,
                        self.model.n_f,
                        self.model.dt_s,
                        self.model.wheelbase_m,
                        self.model.predict_increment,
                        opt._wv,
                        opt._gv,
                        net._np_mean,
                        net._np_std,
                        net.out_scale,
                        hist,
                        fut_u,
                        target,
                    )
                    if wd > 0.0:
                        opt.g += wd * (opt.w - self._w0)  # d/dw of (wd / 2) ||w - w0||^2
                    opt.apply_grad()
                self.last_loss = loss
                self._average()
                self._e_fn = self._numpy_fn()
                self._net_stale = True
                self.n_updates += 1
                self._snapshots.append((self._n_seen, self._e_fn))
        if self.cfg.weighting is Weighting.ADAPTIVE or self.cfg.track_adaptive:
            self._adaptive_step()
        self._evaluate()
        self.last_update_ms = (time.perf_counter() - t0) * 1e3

    def _residual_at(self, limit: int):
        """The newest residual snapshot trained on at most ``limit`` frames (None: none kept)."""
        for n_seen, fn in reversed(self._snapshots):
            if n_seen <= limit:
                return fn
        return None

    def _adaptive_step(self) -> None:
        """Score f and f + e (current weights) on the latest complete N-step windows and fold the
        k-step sums into the adaptive weighting (module docstring, "Adaptive weighting")."""
        cfg = self.cfg
        n_f, n = self.model.n_f, cfg.N
        frames = np.asarray(self._frames)
        span = n_f + 1 + n
        if frames.shape[0] < span:
            return
        n_win = min(cfg.adaptive_windows, (frames.shape[0] - span) // cfg.adaptive_stride + 1)
        ends = frames.shape[0] - cfg.adaptive_stride * np.arange(n_win)
        wins = np.stack([frames[e - span : e] for e in ends])  # (W, n_f + 1 + N, 4)
        if cfg.adaptive_eval is AdaptiveEval.CURRENT:
            groups = [(self._e_fn, np.arange(n_win))]
        else:  # each window with the residual of its start: trained on frames up to its last history frame
            groups = []
            for j, e in enumerate(ends):
                fn = self._residual_at(self._n_seen - frames.shape[0] + int(e) - n)
                if fn is not None:
                    groups.append((fn, np.array([j])))
            if not groups:
                return
        d_parts, big_parts = [], []
        for e_fn, idx in groups:
            w = wins[idx]
            hist = np.concatenate([w[:, : n_f + 1]] * 2)
            future_u = np.concatenate([w[:, n_f + 1 : -1][..., [FV, FDELTA]]] * 2)
            lam = np.concatenate([np.zeros((idx.size, n)), np.ones((idx.size, n))])
            _, omega = rollout_frames_numpy(self.model, hist, future_u, e_fn, lam, self._nominal)
            d_parts.append(omega[: idx.size] - w[:, n_f + 1 :, FOMEGA])  # the nominal's k-step error
            big_parts.append(omega[idx.size :] - omega[: idx.size])  # the residual's k-step contribution
        d, big_d = np.concatenate(d_parts), np.concatenate(big_parts)
        beta = self._ad_beta
        self._ad_dD = beta * self._ad_dD + (d * big_d).mean(axis=0)
        self._ad_DD = beta * self._ad_DD + (big_d**2).mean(axis=0)
        self._ad_dd = beta * self._ad_dd + (d**2).mean(axis=0)
        self._ad_windows += 1
        if self._ad_windows >= cfg.adaptive_min_windows:
            self._ad_lam = adaptive_lambda(self._ad_dD, self._ad_DD)

    def adaptive_lambdas(self, n: int | None = None) -> np.ndarray:
        """The adaptive ``lambda_e(k)``, k = 0..n-1 (default N; past N the last value is held)."""
        n = self.cfg.N if n is None else int(n)
        lam = self._ad_lam
        return lam[:n].copy() if n <= lam.size else np.concatenate([lam, np.full(n - lam.size, lam[-1])])

    def adaptive_mse(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forgetting-weighted k-step MSE of f, f + e and f + lambda e (first order) on the
        remembered windows, each ``(N,)`` (NaN before any window)."""
        beta = self._ad_beta
        w = (1.0 - beta**self._ad_windows) / (1.0 - beta) if self._ad_windows else np.full(beta.shape, np.nan)
        lam = self._ad_lam
        mse_f = self._ad_dd / w
        mse_fe = (self._ad_dd + 2.0 * self._ad_dD + self._ad_DD) / w
        mse_w = (self._ad_dd + 2.0 * lam * self._ad_dD + lam**2 * self._ad_DD) / w
        return mse_f, mse_fe, mse_w

    def _average(self) -> None:
        """Fold the new iterate into the EMA the predictions use (``cfg.average``)."""
        a = self.cfg.average
        self._w_avg = a * self._w_avg + (1.0 - a) * self._opt.w

    def _evaluation_residual(self):
        """The residual sigma_fe is computed with (prequential); None: no honest one yet."""
        # the newest residual trained on frames up to the start of the n_e window only (it has seen
        # none of the omegas it is judged on): the rollout it could have predicted there
        return self._residual_at(self._n_seen - self.cfg.n_e)

    def _evaluate(self) -> None:
        """Rolling MSEs of omega over the last n_e ticks (f, f + e, weighted) and the s_e rule."""
        n_f, n_e = self.model.n_f, self.cfg.n_e
        e_fn = self._evaluation_residual()
        if len(self._frames) < n_f + n_e + 1 or e_fn is None:
            self.s_e = 0
            self.sigma_f = self.sigma_fe = self.sigma_w = float("nan")
            return
        frames = np.asarray(self._frames)[-(n_f + n_e + 1) :]
        hist = np.broadcast_to(frames[: n_f + 1], (4, n_f + 1, FRAME_DIM))
        future_u = np.broadcast_to(frames[n_f + 1 : -1][:, [FV, FDELTA]], (4, n_e - 1, 2))
        lam = np.stack([np.zeros(n_e), np.ones(n_e), lambda_schedule(1, self.cfg.n_c, n_e), self.adaptive_lambdas(n_e)])
        _, omega = rollout_frames_numpy(self.model, hist, future_u, e_fn, lam, self._nominal)
        mse = np.mean((omega - frames[n_f + 1 :, FOMEGA]) ** 2, axis=1)
        self.sigma_f, self.sigma_fe = float(mse[0]), float(mse[1])
        # eq. 8 switch: the residual is trusted only when it clearly beats the nominal model
        self.s_e = s_e_rule(self.sigma_f, self.sigma_fe, self.cfg.epsilon)
        if self.cfg.weighting is Weighting.ADAPTIVE:
            # sigma_w: the rolling MSE of the model the MPC predicts with (f + lambda_e e, adaptive)
            self.sigma_w = float(mse[3])
        else:
            self.sigma_w = float(mse[2]) if self.s_e else self.sigma_f

    # ------------------------------------------------------------------ outputs
    def e_omega_numpy(self, z: np.ndarray) -> np.ndarray:
        """Current residual ``e_omega``: ``(B, n_in) -> (B,)``."""
        return self._e_fn(np.atleast_2d(z))

    def lambdas(self, n: int | None = None) -> np.ndarray:
        """``lambda_e(k)`` for ``k = 0..n-1`` (default ``n = cfg.N``) of the configured weighting:
        eq. 8 with the current s_e, or the adaptive per-step weights (``cfg.weighting``)."""
        if self.cfg.weighting is Weighting.ADAPTIVE:
            return self.adaptive_lambdas(n)
        return lambda_schedule(self.s_e, self.cfg.n_c, self.cfg.N if n is None else n)

    @property
    def active(self) -> bool:
        """Whether the residual enters the prediction now (eq. 8: s_e = 1; adaptive: any lambda > 0)."""
        if self.cfg.weighting is Weighting.ADAPTIVE:
            return bool(np.any(self._ad_lam > 0.0))
        return bool(self.s_e)

    def weights_flat(self) -> np.ndarray:
        """The parameter vector w for :func:`training.casadi_model.residual_casadi` (the averaged weights
        that ``e_omega_numpy`` evaluates)."""
        return self._w_avg.copy()

    def load_flat(self, w: np.ndarray) -> None:
        """Set the residual weights from a flat vector w (e.g. replaying a logged run)."""
        w = np.asarray(w, dtype=np.float64)
        if w.shape != self._opt.w.shape:
            raise ValueError(f"weight vector must have shape {self._opt.w.shape}, got {w.shape}")
        self._opt.w[:] = w
        self._w_avg = w.copy()  # the average restarts at w
        self._e_fn = self._numpy_fn()
        self._net_stale = True
        self._snapshots.append((self._n_seen, self._e_fn))
