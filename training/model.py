"""The nominal kinematic model f of paper eq. 4: Ackermann rows for the vehicle, an MLP for omega_zeta.

``f_omega(z_k) = omega_zeta_{k+1}`` with ``z_k`` laid out as in :mod:`training.features`. Inside
the model ``z`` is normalised with the saved per-feature mean/std, fed through an MLP (hidden
64-32-16, tanh; paper Sec. VI-B), and the output is de-normalised::

    omega_{k+1} = b_k + out_mean + out_std * mlp((z_k - z_mean) / z_std)
    b_k = omega_k   if predict_increment (the MLP learns the change over one tick)
          0         otherwise (the MLP learns omega_{k+1} directly)

Both variants are exactly an MLP of ``z_k`` plus an affine map, so the CasADi twin
(:mod:`training.casadi_model`) reproduces it bit for bit in float64.

The rest of eq. 4 (the vehicle rows and ``zeta += omega dt``) is in :func:`ackermann_step` and, for
the hitch angle only, :func:`theta_step`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict, cast

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from training.features import FOMEGA, FRAME_DIM, n_features
from twin.paper import PAPER_HORIZON
from twin.state import IDELTA, IOMEGA, IPSI, IV, IX, IY, IZETA

NOMINAL_HIDDEN: tuple[int, ...] = (64, 32, 16)  # paper Sec. VI-B


class NumpyParams(TypedDict):
    """:meth:`NominalModel.numpy_params`: the float64 copies the numpy/CasADi versions use."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    z_mean: np.ndarray
    z_std: np.ndarray
    out_mean: float
    out_std: float


class MLP(nn.Module):
    """Fully connected ``n_in -> hidden... -> 1`` with tanh between layers, linear output."""

    def __init__(self, n_in: int, hidden: Sequence[int], dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        sizes = [int(n_in), *[int(h) for h in hidden], 1]
        self.sizes = tuple(sizes)
        self.layers = nn.ModuleList(nn.Linear(a, b, dtype=dtype) for a, b in zip(sizes[:-1], sizes[1:], strict=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers[:-1]:
            x = torch.tanh(layer(x))
        return self.layers[-1](x).squeeze(-1)

    @property
    def linears(self) -> list[nn.Linear]:
        """``layers`` typed as what they are (``nn.ModuleList`` indexes as plain ``nn.Module``)."""
        return [cast(nn.Linear, layer) for layer in self.layers]

    def numpy_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``[(W (out, in), b (out,)), ...]`` as float64 copies."""
        return [
            (
                layer.weight.detach().to(torch.float64).cpu().numpy().copy(),
                layer.bias.detach().to(torch.float64).cpu().numpy().copy(),
            )
            for layer in self.linears
        ]


def mlp_numpy(layers: Sequence[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """Numpy forward of :class:`MLP` (tanh hidden, linear output): ``(B, n_in) -> (B,)``."""
    h = np.asarray(x, dtype=np.float64)
    for i, (w, b) in enumerate(layers):
        h = h @ w.T + b
        if i < len(layers) - 1:
            h = np.tanh(h)
    return h[..., 0]


class NominalModel(nn.Module):
    """Nominal model f (eq. 4). ``f_omega`` maps ``z (B, 4 (n_f + 1))`` to ``omega_{k+1} (B,)``.

    Attributes: ``n_f`` (history frames), ``dt_s`` (control period), ``wheelbase_m`` (the vehicle's
    l in eq. 4, read from the dataset, which took it from ``twin.params.SystemParams``),
    ``hidden``, ``predict_increment``, ``horizon`` (the N it was trained for).
    """

    # buffers (register_buffer in __init__)
    z_mean: torch.Tensor
    z_std: torch.Tensor
    out_mean: torch.Tensor
    out_std: torch.Tensor

    def __init__(
        self,
        *,
        n_f: int,
        dt_s: float,
        wheelbase_m: float,
        hidden: Sequence[int] = NOMINAL_HIDDEN,
        predict_increment: bool = True,
        frame_mean: npt.ArrayLike | None = None,
        frame_std: npt.ArrayLike | None = None,
        out_mean: float = 0.0,
        out_std: float = 1.0,
        horizon: int = PAPER_HORIZON.N,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__()
        if n_f < 0:
            raise ValueError(f"n_f must be >= 0, got {n_f}")
        if not (dt_s > 0.0 and wheelbase_m > 0.0):
            raise ValueError(f"dt_s and wheelbase_m must be positive, got {dt_s}, {wheelbase_m}")
        self.n_f = int(n_f)
        self.dt_s = float(dt_s)
        self.wheelbase_m = float(wheelbase_m)
        self.hidden = tuple(int(h) for h in hidden)
        self.predict_increment = bool(predict_increment)
        self.horizon = int(horizon)
        self.n_in = n_features(self.n_f)
        fm = np.zeros(FRAME_DIM) if frame_mean is None else np.asarray(frame_mean, dtype=np.float64)
        fs = np.ones(FRAME_DIM) if frame_std is None else np.asarray(frame_std, dtype=np.float64)
        if fm.shape != (FRAME_DIM,) or fs.shape != (FRAME_DIM,) or np.any(fs <= 0.0):
            raise ValueError("frame_mean/frame_std must have 4 entries, std > 0")
        # per-frame statistics, the same for every history slot
        self.register_buffer("z_mean", torch.tensor(np.tile(fm, self.n_f + 1), dtype=dtype))
        self.register_buffer("z_std", torch.tensor(np.tile(fs, self.n_f + 1), dtype=dtype))
        self.register_buffer("out_mean", torch.tensor(float(out_mean), dtype=dtype))
        self.register_buffer("out_std", torch.tensor(float(out_std), dtype=dtype))
        self.mlp = MLP(self.n_in, self.hidden, dtype=dtype)
        self._omega_index = FRAME_DIM * self.n_f + FOMEGA  # omega_k inside z_k

    # ---------------------------------------------------------------- omega row of eq. 4
    def normalise(self, z: torch.Tensor) -> torch.Tensor:
        return (z - self.z_mean) / self.z_std

    def f_omega(self, z: torch.Tensor) -> torch.Tensor:
        """``omega_zeta_{k+1}`` from ``z_k``: ``(B, n_in) -> (B,)`` (eq. 4, last row)."""
        y = self.out_mean + self.out_std * self.mlp(self.normalise(z))
        if self.predict_increment:
            y = y + z[..., self._omega_index]
        return y

    forward = f_omega

    # ---------------------------------------------------------------- numpy twin
    def numpy_params(self) -> NumpyParams:
        """Everything the numpy/CasADi versions need, as float64 arrays."""
        return {
            "layers": self.mlp.numpy_layers(),
            "z_mean": self.z_mean.detach().to(torch.float64).cpu().numpy().copy(),
            "z_std": self.z_std.detach().to(torch.float64).cpu().numpy().copy(),
            "out_mean": float(self.out_mean),
            "out_std": float(self.out_std),
        }

    def f_omega_numpy(self, z: np.ndarray, params: NumpyParams | None = None) -> np.ndarray:
        """Numpy float64 ``f_omega``: ``(B, n_in)`` or ``(n_in,)`` -> ``(B,)`` or scalar array."""
        p = self.numpy_params() if params is None else params
        z = np.asarray(z, dtype=np.float64)
        y = p["out_mean"] + p["out_std"] * mlp_numpy(p["layers"], (z - p["z_mean"]) / p["z_std"])
        if self.predict_increment:
            y = y + z[..., self._omega_index]
        return y

    # ---------------------------------------------------------------- description
    def spec(self) -> dict:
        return {
            "n_f": self.n_f,
            "dt_s": self.dt_s,
            "wheelbase_m": self.wheelbase_m,
            "hidden": list(self.hidden),
            "activation": "tanh",
            "predict_increment": self.predict_increment,
            "horizon": self.horizon,
            "n_in": self.n_in,
        }


def theta_step(theta, omega, v, delta, dt_s: float, wheelbase_m: float):
    """Hitch angle after one tick of eq. 4: ``theta + dt (v tan(delta) / l - omega_zeta)``.

    (psi row minus zeta row; works on numpy arrays, torch tensors and CasADi symbols alike.)
    """
    tan = torch.tan if isinstance(delta, torch.Tensor) else np.tan
    return theta + dt_s * (v * tan(delta) / wheelbase_m - omega)


def ackermann_step(
    x: np.ndarray, u: np.ndarray, omega_next: np.ndarray | float, dt_s: float, wheelbase_m: float
) -> np.ndarray:
    """Full-state eq. 4 with the MLP output given: ``x (..., 5), u (..., 2) -> x_{k+1} (..., 5)``."""
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    out = np.empty_like(x)
    v, delta = u[..., IV], u[..., IDELTA]
    out[..., IX] = x[..., IX] + v * np.cos(x[..., IPSI]) * dt_s
    out[..., IY] = x[..., IY] + v * np.sin(x[..., IPSI]) * dt_s
    out[..., IPSI] = x[..., IPSI] + v * np.tan(delta) * dt_s / wheelbase_m
    out[..., IZETA] = x[..., IZETA] + x[..., IOMEGA] * dt_s
    out[..., IOMEGA] = omega_next
    return out
