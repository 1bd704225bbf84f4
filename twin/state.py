"""The paper's state and input vectors (Sec. IV-A), named once for every package.

State ``x = [x_f, y_f, psi, zeta, omega_zeta]``: rear-axle centre, vehicle yaw, trailer yaw, trailer
yaw rate. Input ``u = [v, delta]``. ``psi`` and ``zeta`` are kept unwrapped (continuous); the hitch
angle ``theta = psi - zeta`` is wrapped to (-pi, pi].
"""

from __future__ import annotations

import numpy as np

STATE_NAMES: tuple[str, ...] = ("x_f", "y_f", "psi", "zeta", "omega_zeta")
STATE_UNITS: tuple[str, ...] = ("m", "m", "rad", "rad", "rad/s")
INPUT_NAMES: tuple[str, ...] = ("v", "delta")
INPUT_UNITS: tuple[str, ...] = ("m/s", "rad")

IX, IY, IPSI, IZETA, IOMEGA = range(5)
IV, IDELTA = range(2)
STATE_DIM = len(STATE_NAMES)
INPUT_DIM = len(INPUT_NAMES)


def wrap_angle(a):
    """Wrap an angle (scalar or array) to (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def hitch_angle(state):
    """theta = psi - zeta, wrapped (scalar for one state, array for (T, 5))."""
    s = np.asarray(state, dtype=float)
    return wrap_angle(s[..., IPSI] - s[..., IZETA])


def unwrap_continue(prev_unwrapped: float, new_wrapped: float) -> float:
    """Continue an unwrapped angle with a new wrapped reading (shortest step)."""
    return prev_unwrapped + float(wrap_angle(new_wrapped - prev_unwrapped))
