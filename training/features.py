"""The feature vector ``z_k`` shared by the nominal and residual MLPs (INTERFACES.md, "training").

One *frame* is ``(theta, omega_zeta, v, delta)`` at one control tick; ``z_k`` stacks the last
``n_f + 1`` frames, oldest first::

    z_k = [theta_{k-n_f}, omega_{k-n_f}, v_{k-n_f}, delta_{k-n_f}, ..., theta_k, omega_k, v_k, delta_k]

so frame ``j`` (0 = oldest) occupies ``z[FRAME_DIM * j : FRAME_DIM * (j + 1)]`` and the latest frame
is the last ``FRAME_DIM`` entries (paper eq. 4: ``f_omega(theta_{k-n_f:k}, omega_{k-n_f:k}, u_{k-n_f:k})``).
"""

from __future__ import annotations

import numpy as np

from twin.state import IDELTA, IOMEGA, IV, hitch_angle

FRAME_FEATURES: tuple[str, ...] = ("theta", "omega_zeta", "v", "delta")
FRAME_UNITS: tuple[str, ...] = ("rad", "rad/s", "m/s", "rad")
FTHETA, FOMEGA, FV, FDELTA = range(4)
FRAME_DIM = len(FRAME_FEATURES)


def n_features(n_f: int) -> int:
    """Length of ``z_k`` for ``n_f`` history frames: ``4 (n_f + 1)``."""
    return FRAME_DIM * (int(n_f) + 1)


def frame_features(state: np.ndarray, inp: np.ndarray) -> np.ndarray:
    """Frames ``(..., 4)`` from states ``(..., 5)`` and inputs ``(..., 2)``.

    ``theta = wrap(psi - zeta)`` via :func:`twin.state.hitch_angle`.
    """
    state = np.asarray(state, dtype=np.float64)
    inp = np.asarray(inp, dtype=np.float64)
    out = np.empty(state.shape[:-1] + (FRAME_DIM,), dtype=np.float64)
    out[..., FTHETA] = hitch_angle(state)
    out[..., FOMEGA] = state[..., IOMEGA]
    out[..., FV] = inp[..., IV]
    out[..., FDELTA] = inp[..., IDELTA]
    return out


def stack_history(frames: np.ndarray, n_f: int) -> np.ndarray:
    """All feature vectors of a frame sequence: ``(T, 4)`` -> ``(T - n_f, 4 (n_f + 1))``.

    Row ``i`` is ``z_{i + n_f}`` (it ends with frame ``i + n_f``).
    """
    frames = np.asarray(frames, dtype=np.float64)
    t = frames.shape[0] - n_f
    if t <= 0:
        return np.zeros((0, n_features(n_f)), dtype=np.float64)
    return np.concatenate([frames[j : j + t] for j in range(n_f + 1)], axis=-1)
