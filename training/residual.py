"""Residual kinematics e (paper eq. 5), its online trainer, and the eq. 8 weighting.

``e_omega(z_k)`` is a small MLP (hidden 32-16, tanh; Sec. VI-B) on the same feature vector as the
nominal ``f_omega`` (normalised with the nominal model's statistics), trained online on the latest
``n_t = 200`` ticks to correct the nominal's error ``omega_{k+1} - f_omega(z_k)``.

Online loss (our choice, Alg. 1 applied to the residual): the MSE of omega_zeta *rolled out* by
f + e over ``loss_horizon = h`` ticks from every measured history in the window, predictions fed
back (exact backprop through f and e, :func:`rolling_loss_grad`), plus a weight decay toward the
initial weights (whose output layer is zero, i.e. toward e = 0 = "trust the nominal"). Why not the
one-step (teacher-forced) loss: on the twin the measured omega carries IMU noise (0.01 rad/s) in
both the target omega_{k+1} and the input omega_k, so the one-step target of the increment model
is mostly differenced noise (lag-1 autocorrelation about -0.4 for the trained trailers) and, for
the wheel-less box and the heavy flight case, stick-slip that z cannot explain; a 1089-weight
net fitted to 200 such targets every tick chases them and makes f + e *worse* than f at k = 1.
In an h-step rollout the noise enters once, not per step, and only the error that persists over
several ticks (the part that accumulates in the MPC's horizon) pays off. ``loss_horizon = 1`` is
exactly the one-step loss.

Weighted combination (eq. 7, eq. 8)::

    omega_{k+1} = f_omega(z_k) + lambda_e(k) e_omega(z_k),   lambda_e(k) = s_e max(1 - k / n_c, 0)
    s_e = 1  iff  sigma_fe / sigma_f < epsilon

with sigma_f, sigma_fe, sigma_w the MSE of omega_zeta *rolling*-predicted over the last ``n_e``
ticks by f, by f + e and by the weighted model, all started from the measured history at
``t - n_e`` and driven by the recorded inputs. ``sigma_eval = "prequential"`` (default) rolls f + e
with the residual as it was when that prediction could have been made (the newest weights that
had seen no target inside the n_e window), so s_e judges out-of-sample predictions: the current
weights have just been fitted on these very ticks, and judging them there ("in_sample", the old
behaviour) switched s_e on 60-90 % of the time on the twin while f + e was worse than f.

Adaptive weighting (``ResidualConfig.weighting = "adaptive"``, our rule beside eq. 8): every tick
the newest complete N-step window (history measured, inputs recorded, its N targets omega measured
by now) is rolled out by f and by f + e with the residual the MPC had at the window's start
(prequential, as sigma_fe: trained before any of its targets), giving per step k the nominal's error
d_k = omega_f,k - omega_k and the residual's contribution D_k = omega_fe,k - omega_f,k. With the
sums S_dD(k) of d_k D_k and S_DD(k) of D_k^2, exponentially forgotten (time constants tau_k
below)::

    lambda_LS(k) = clip(-S_dD(k) / S_DD(k), 0, 1)

is the least-squares weight of the prediction omega_f + lambda D over the remembered windows: it
minimises their k-step MSE of f + lambda e (to first order in lambda: the rollout feeds lambda e back;
the interpolation between the f and f + e rollouts is exact at lambda = 0 and 1), so on those
windows it is never worse than the better of f (lambda = 0) and f + e (lambda = 1) at any k.

Step k's sums are forgotten with time constant tau_k = max(20, 4 k) ticks
(``adaptive_memory_per_step`` = 4), not with one 20-tick memory at every step: windows that start j
ticks apart share k - j of their k steps, so a memory of tau ticks holds only about tau / k
independent k-step errors (one or two at k = 20-30 with 20 ticks, i.e. one manoeuvre), and the
long-horizon verdict is then a delayed copy of the last manoeuvre, not an estimate for the next one.
Measured on the generalization course (seed 0, k = 25, 20-tick memory, all ten conditions): the
windows' verdict (S_DD + 2 S_dD < 0) at tick t correlates +0.6 to +0.9 with the realized advantage of
f + e over f for the predictions made at t - 40 (the windows it summarises) and -0.24 to +0.10 with those
it weights (made at t and t + 20). tau_k = 4 k keeps about four independent windows per step from
k = 5 on, and the 20 ticks, which follow a quickly changing residual, at k <= 5.

The rule used (``adaptive_rule = "least_squares"``, default) is lambda_LS(k). ``"select"`` (the
default before the per-step memory) is::

    lambda_e(k) = 1              where S_DD(k) + 2 S_dD(k) < 0   (f + e beat f on the windows)
                  lambda_LS(k)   elsewhere

meant against the LS weight's low bias out of sample: (1) D is the contribution of a residual that is
at least N ticks old (prequential), and the one the MPC uses now has learned since; (2) D carries
noise that does not correlate with d, which inflates S_DD and attenuates -S_dD / S_DD toward 0 (the
errors-in-variables bias of a regression slope). On the windows both rules are never worse than the
better of f and f + e. Its hard switch between 1 and a weight below 1/2 follows the noise of the
verdict; with the per-step memory it was no better than LS (measured below). For the first
``adaptive_min_windows`` windows lambda_e = 0 (trust the nominal).

Out of sample the bound is not guaranteed, and measured it is not met everywhere: the windows judge
the residual as it was N ticks ago (a residual that is still improving is trusted late), the
remembered manoeuvres differ from the next one, and the first-order interpolation is least exact far
out. Measured worst adaptive / min(f, f + e) over k = 1..30 on the twin's generalization course
(before the physics change, LS rule; suitcase, flight case 10 kg, storage box, pushes): prequential as
above 1.07, 1.00, 1.39, 1.16; ``adaptive_eval = "current"`` (the current residual on the last 8
windows, ends 4 ticks apart, memory 3 ticks: in-sample, as these windows are in its training window)
1.46, 1.22, 1.11, 1.14. Prequential is the default: it is the honest (out-of-sample) estimate,
consistent with sigma_fe, and costs one rollout of 2 x N steps per tick. With the physics of the tow
bar and the castor laws (the box before its slider), same course and error sources, LS -> select:
storage box 1.216 -> 1.170 (seeds 1, 2: 1.180 -> 1.175, 1.203 -> 1.154), luggage cart 1.099 ->
1.023, low-friction turns 1.045 -> 1.043, trolley 10 kg 1.021 -> 1.004, off-centre payload 1.010 ->
1.007, pushes 1.000 -> 1.005, flight case 40 kg 1.006 -> 0.999, suitcase 0.996 -> 1.000: that box
stayed above 1.05 (f + e was the best model there at every k, and the windows, judging a residual
30+ ticks old, select it late at k >= 20); with the box's slider physics every condition is <= 1.043
(``make evaluate``, docs/evaluation.md). Longer memories (50, 100 ticks) helped the old box and hurt
the luggage cart (LS: 1.153 / 1.138; select: 1.086 / 1.089); 20 ticks was kept then. On the analytic
plant with the residual frozen (tests/test_residual.py) both rules meet 1.05 on pure noise (select
1.018, 1.047 for two seeds); under a drift neither does (LS 1.105, 1.428; select 1.051, 1.332),
where both beat eq. 8 by far (those four figures: memory 20 at every step).

With the castor tyres and the model retrained on them, same course and error sources, worst
adaptive / min(f, f + e) over k = 1..30, select with memory 20 -> LS with tau_k = max(20, 4 k), twin
seed 0 / seed 1: trolley 10 kg 1.066 -> 1.029 / 1.004 -> 1.003, trolley 40 kg 1.067 -> 1.034 /
1.004 -> 1.003, flight case 10 kg 1.048 -> 0.993 / 1.075 -> 0.999, flight case 40 kg 1.026 -> 0.991 /
1.002 -> 0.998, suitcase 0.995 -> 0.989 / 1.513 -> 1.130, storage box 1.004 -> 1.000 / 1.084 -> 1.003,
off-centre payload 1.068 -> 1.034 / 1.004 -> 1.003, low-friction turns 1.052 -> 0.993 / 1.082 ->
1.006, luggage cart 1.066 -> 1.094 / 1.141 -> 1.178 (worse), pushes 1.170 -> 1.123 / 1.073 -> 1.024:
<= 1.05 in 4 -> 8 of 10 on both seeds, the luggage cart, the pushes (seed 0) and the suitcase (seed 1)
still above. The others measured on the same drives (<= 1.05 on seed 0 / 1, worst ratio): select,
memory 20: 4 / 4 (1.170 / 1.513); LS, 20: 5 / 7 (1.176 / 1.218); select 50: 9 / 7 (1.109 / 1.316);
select 100: 9 / 8 (1.088 / 1.230); select 400: 6 / 9 (1.076 / 1.156); select, max(20, 4 k): 8 / 7
(1.119 / 1.353); select, max(20, 10 k): 8 / 8 (1.092 / 1.225); LS, max(20, 4 k): 8 / 8 (1.123 /
1.178; mean ratio 1.028 / 1.035, against 1.023 / 1.041 for select 100 and 1.034 / 1.016 for select
400: no variant is best on every count; the per-step memory keeps 20 ticks at k <= 5, where the long
fixed ones hurt the storage box on seed 0, 1.040 / 1.047 at k = 4-6). Setting lambda_e = 1 at
every step before the last one where the windows favour f + e (its k-step error needs f + e at all
earlier steps) did not help (seed 0, memory 20: trolley 1.075). Held out (seed 2, not used to
choose), old -> new in the same order: 1.000 -> 1.000, 1.001 -> 1.001, 1.346 -> 1.176, 1.199 ->
1.094, 1.619 -> 1.351, 1.134 -> 1.013, 1.001 -> 1.001, 1.365 -> 1.189, 1.150 -> 1.121, 1.145 ->
1.059: <= 1.05 in 3 -> 4 of 10, none worse (select 400: 8 of 10 there).

Weight vector ``w`` (what :func:`training.casadi_model.residual_casadi` takes as a parameter):
for each layer in order, ``W`` (out x in) flattened row-major, then ``b`` (out); see
:func:`residual_layout`. With ``n_f = 3`` (``n_in = 16``) and hidden (32, 16): ``n_w = 1089``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from training.features import FDELTA, FOMEGA, FRAME_DIM, FTHETA, FV, frame_features
from training.model import MLP, NominalModel, NumpyParams, mlp_numpy
from training.rollout import rollout_frames_numpy
from twin import paper

RESIDUAL_HIDDEN: tuple[int, ...] = (32, 16)  # paper Sec. VI-B
SIGMA_EVAL_MODES: tuple[str, ...] = ("prequential", "in_sample")
WEIGHTINGS: tuple[str, ...] = ("eq8", "adaptive")  # the paper's eq. 8 | per-step lambda from measured error
ADAPTIVE_RULES: tuple[str, ...] = ("select", "least_squares")  # see adaptive_lambda


@dataclass(frozen=True)
class ResidualConfig:
    """Online residual settings; defaults are the paper's (Sec. VI-B) where it gives them."""

    n_t: int = paper.N_T  # training window (ticks)
    n_e: int = paper.N_E  # evaluation window for sigma_f / sigma_fe / sigma_w (ticks)
    epsilon: float = paper.EPSILON  # s_e threshold on sigma_fe / sigma_f
    # lambda_e cutoff step; in a run it is the MPC's n_c too (nav.config.resolve_config ties them)
    n_c: int = paper.N_C
    hidden: tuple[int, ...] = RESIDUAL_HIDDEN
    lr: float = 3e-3  # Adam, kept across ticks (our choice: fast enough to track a drift in ~50 ticks)
    # Our choices below (the paper gives none), tuned on the twin's generalization course and the
    # analytic drift test, within the 5 ms per-tick budget (~3 ms median on the 2-core machine):
    steps_per_update: int = 3  # gradient steps per 10 Hz tick (0: never train; e stays 0)
    loss_horizon: int = 5  # h: rolling-loss ticks; the first third of n_c, where lambda_e >= 2/3
    #                        (1 = the one-step teacher-forced loss; 10-15 were no better, 2-3x dearer)
    max_windows: int = 16  # rollout windows per gradient step (strided over the n_t window, rotating)
    weight_decay: float = 1e-2  # L2 toward the initial weights (zero output layer: toward e = 0)
    sigma_eval: str = "prequential"  # "prequential" (out-of-sample, default) | "in_sample" (old)
    # Polyak averaging: the residual that predicts (e_omega_numpy, weights_flat for the MPC, the
    # sigmas) is an exponential moving average of the Adam iterates, started at w0 (e = 0), time
    # constant 1 / (1 - average) = 20 ticks. The raw iterate chases the noise of the latest window;
    # on the twin's generalization course (scored after the n_t warm-up) the average moved the f + e
    # crossover with f from k = 4 to k = 16 for the heavy trolley, helped the storage box, and was
    # within a few percent of the raw iterate elsewhere (slightly worse at k = 5 for the heavy flight
    # case and the suitcase). 20 ticks keep it following a change of trailer or floor within ~2 s
    # (0.98 gave similar curves; 0.995 and up lag). 0 = predict with the raw iterate.
    average: float = 0.95
    horizon: int = paper.HORIZON_N  # N, length of lambdas() for the MPC (a run: the MPC's N)
    seed: int = 0
    # Weighting of e in the combination f + lambda_e(k) e (eq. 7d): "eq8" is the paper's fixed
    # ramp with the s_e switch; "adaptive" picks lambda_e(k) per prediction step from the residual's
    # measured k-step error (see :meth:`OnlineResidual.adaptive_lambdas`).
    # ``lambdas()`` returns the configured one.
    weighting: str = "eq8"
    # compute the adaptive weights also under weighting="eq8" (the experiments score both from one
    # residual); off by default: an eq. 8 stack pays nothing for them
    track_adaptive: bool = False
    # adaptive: the latest ``adaptive_windows`` complete N-step windows, their ends
    # ``adaptive_stride`` ticks apart, are rolled out every tick, and their k-step sums are
    # forgotten with time constant ``adaptive_memory_ticks`` (module docstring, "Adaptive
    # weighting", for the measured alternatives: 8 x 4 windows with memory 3 for "current")
    adaptive_windows: int = 1
    adaptive_stride: int = 1
    adaptive_memory_ticks: float = 20.0
    # adaptive: the memory of step k's sums grows with k, tau_k = max(adaptive_memory_ticks,
    # adaptive_memory_per_step * k) ticks (k = 1..N): windows that start j ticks apart share k - j of
    # their k steps, so a memory of tau ticks holds about tau / k independent k-step errors: 4 of
    # them from k = 5 on (module docstring, "Adaptive weighting"); 0 = the same memory at every step
    adaptive_memory_per_step: float = 4.0
    # adaptive: roll every window with the residual the MPC had at the window's start, trained
    # before any of its targets ("prequential", default), or with the current one ("current")
    adaptive_eval: str = "prequential"
    # adaptive: lambda_e stays 0 (trust the nominal) for the first ticks with complete windows (n_e).
    adaptive_min_windows: int = 15
    # adaptive: "least_squares" (default): the clipped LS weight at every step; "select": f + e
    # (lambda = 1) at the steps where the remembered windows show it better than f, the LS weight
    # elsewhere (module docstring, "Adaptive weighting", for the measured difference)
    adaptive_rule: str = "least_squares"

    def __post_init__(self) -> None:
        if self.n_t < 1 or self.n_e < 1 or self.n_c < 1 or self.steps_per_update < 0:
            raise ValueError("n_t, n_e, n_c must be >= 1 and steps_per_update >= 0")
        if not self.epsilon > 0.0 or not self.lr > 0.0:
            raise ValueError("epsilon and lr must be positive")
        if self.loss_horizon < 1 or self.max_windows < 1 or not self.weight_decay >= 0.0:
            raise ValueError("loss_horizon and max_windows must be >= 1 and weight_decay >= 0")
        if not 0.0 <= self.average < 1.0:
            raise ValueError(f"average must be in [0, 1), got {self.average}")
        if self.sigma_eval not in SIGMA_EVAL_MODES:
            raise ValueError(f"sigma_eval must be one of {', '.join(SIGMA_EVAL_MODES)}, got {self.sigma_eval!r}")
        if self.adaptive_eval not in ("current", "prequential"):
            raise ValueError(f"adaptive_eval must be 'current' or 'prequential', got {self.adaptive_eval!r}")
        if self.adaptive_rule not in ADAPTIVE_RULES:
            raise ValueError(f"adaptive_rule must be one of {', '.join(ADAPTIVE_RULES)}, got {self.adaptive_rule!r}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {self.weighting!r}")
        if (
            not self.adaptive_memory_ticks >= 1.0
            or not self.adaptive_memory_per_step >= 0.0
            or self.adaptive_min_windows < 1
            or self.horizon < 1
            or self.adaptive_windows < 1
            or self.adaptive_stride < 1
        ):
            raise ValueError(
                "adaptive_memory_ticks must be >= 1, adaptive_memory_per_step >= 0; adaptive_windows, adaptive_stride, "
                "adaptive_min_windows and horizon >= 1"
            )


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


def adaptive_lambda(s_dD: np.ndarray, s_DD: np.ndarray, rule: str = "least_squares") -> np.ndarray:
    """Per-step lambda from the remembered sums (0 where the residual contributed nothing, S_DD = 0).

    ``"least_squares"``: ``clip(-S_dD / S_DD, 0, 1)``, the least-squares lambda of
    ``omega_f + lambda (omega_fe - omega_f)`` against the measured omega. ``"select"``: 1 where f + e
    beats f on the remembered windows (``S_dd + 2 S_dD + S_DD < S_dd``, i.e. the unclipped LS weight
    exceeds 1/2), the LS weight elsewhere. See the module docstring ("Adaptive weighting")."""
    s_dD = np.asarray(s_dD, dtype=np.float64)
    s_DD = np.asarray(s_DD, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(s_DD > 0.0, -s_dD / np.where(s_DD > 0.0, s_DD, 1.0), 0.0)
    lam = np.clip(np.nan_to_num(lam, nan=0.0), 0.0, 1.0)
    if rule == "select":
        lam = np.where((s_DD > 0.0) & (2.0 * s_dD + s_DD < 0.0), 1.0, lam)
    elif rule != "least_squares":
        raise ValueError(f"rule must be one of {', '.join(ADAPTIVE_RULES)}, got {rule!r}")
    return lam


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
        self._frames: deque[np.ndarray] = deque(maxlen=max(cfg.n_t, cfg.n_e, cfg.horizon) + model.n_f + 1)
        self._e_fn = self._net.numpy_fn()
        self._w0 = self._opt.w.copy()  # weight-decay anchor: the initial weights (e = 0)
        self._w_avg = self._opt.w.copy()  # the weights that predict (cfg.average): starts at w0 (e = 0)
        self._n_seen = 0  # frames observed in total (the deque saturates)
        # (frames seen when trained, residual fn): the prequential sigma_fe needs the residual as it
        # was before it saw the n_e evaluation ticks (at most n_e + 2 updates old)
        keep = cfg.n_e + 3
        if cfg.adaptive_eval == "prequential" and (cfg.weighting == "adaptive" or cfg.track_adaptive):
            keep = max(keep, cfg.horizon + cfg.adaptive_stride * cfg.adaptive_windows + 3)
        self._snapshots: deque[tuple[int, object]] = deque([(0, self._e_fn)], maxlen=keep)
        # adaptive weighting: exponentially forgotten k-step sums (module docstring)
        self._ad_dD = np.zeros(cfg.horizon)
        self._ad_DD = np.zeros(cfg.horizon)
        self._ad_dd = np.zeros(cfg.horizon)
        self._ad_windows = 0
        self._ad_lam = np.zeros(cfg.horizon)
        self._ad_beta = 1.0 - 1.0 / adaptive_memory(
            cfg.horizon, cfg.adaptive_memory_ticks, cfg.adaptive_memory_per_step
        )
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

    @property
    def n_frames(self) -> int:
        return len(self._frames)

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
        if self.cfg.weighting == "adaptive" or self.cfg.track_adaptive:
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
        n_f, n = self.model.n_f, cfg.horizon
        frames = np.asarray(self._frames)
        span = n_f + 1 + n
        if frames.shape[0] < span:
            return
        n_win = min(cfg.adaptive_windows, (frames.shape[0] - span) // cfg.adaptive_stride + 1)
        ends = frames.shape[0] - cfg.adaptive_stride * np.arange(n_win)
        wins = np.stack([frames[e - span : e] for e in ends])  # (W, n_f + 1 + N, 4)
        if cfg.adaptive_eval == "current":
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
            self._ad_lam = adaptive_lambda(self._ad_dD, self._ad_DD, cfg.adaptive_rule)

    def adaptive_lambdas(self, n: int | None = None) -> np.ndarray:
        """The adaptive ``lambda_e(k)``, k = 0..n-1 (default N; past N the last value is held)."""
        n = self.cfg.horizon if n is None else int(n)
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
        """The residual sigma_fe is computed with (see ``sigma_eval``); None: no honest one yet."""
        if self.cfg.sigma_eval == "in_sample":
            return self._e_fn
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
        if self.cfg.weighting == "adaptive":
            # sigma_w: the rolling MSE of the model the MPC predicts with (f + lambda_e e, adaptive)
            self.sigma_w = float(mse[3])
        else:
            self.sigma_w = float(mse[2]) if self.s_e else self.sigma_f

    # ------------------------------------------------------------------ outputs
    def e_omega_numpy(self, z: np.ndarray) -> np.ndarray:
        """Current residual ``e_omega``: ``(B, n_in) -> (B,)``."""
        return self._e_fn(np.atleast_2d(z))

    def lambdas(self, n: int | None = None) -> np.ndarray:
        """``lambda_e(k)`` for ``k = 0..n-1`` (default ``n = cfg.horizon``) of the configured weighting:
        eq. 8 with the current s_e, or the adaptive per-step weights (``cfg.weighting``)."""
        if self.cfg.weighting == "adaptive":
            return self.adaptive_lambdas(n)
        return lambda_schedule(self.s_e, self.cfg.n_c, self.cfg.horizon if n is None else n)

    @property
    def active(self) -> bool:
        """Whether the residual enters the prediction now (eq. 8: s_e = 1; adaptive: any lambda > 0)."""
        if self.cfg.weighting == "adaptive":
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
