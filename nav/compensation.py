"""Latency compensation of the MPC's initial state (and of the residual's frames).

On the robot the state measured at tick t_k is the pose of ``t_k - pose_latency`` and the trailer
yaw / yaw rate of ``t_k - imu_latency`` (twin.latency), and the command computed now acts from
``t_k + cmd_latency`` on. The model (eq. 4, 7d) assumes that u_k acts from x_k. So every history frame
x_j is predicted forward over ``[t_j - latency, t_j + cmd_latency]`` with the commands acting in that
interval (u_{j-1}, and u_{j-2} where the interval reaches back past t_{j-1} + cmd_latency):
the vehicle with the kinematic rows of eq. 4 (x_f' = v cos psi, y_f' = v sin psi, psi' = v tan(delta)
/ l), the trailer yaw with its measured rate (zeta' = omega), omega held. The shifted frames are
again dt apart and each starts where its command acts, as the model was trained (lock-step).

Steering-servo lag (``steer_lag_s``, twin.latency ``steer_servo_tau_s``): behind the rate limit the
steering angle follows its reference through a first-order lag ``1 / (tau s + 1)``, which the
lock-step model (eq. 4, 7d: delta_k acts from t_k) does not have. At the frequencies a steering
command contains (well below 1 / tau = 12.5 rad/s at tau = 0.08 s) the lag is a dead time of tau:
its phase ``atan(w tau)`` equals the dead time's ``w tau`` to within 1 % for ``w tau < 0.17``, and
its gain is 1 to within 1.5 %. So the steering acts ``cmd_latency + tau`` after it is sent and each
frame is shifted to that instant: over the interval the vehicle turns with the steering commands
delayed by ``cmd_latency + tau`` and moves with the speed commands delayed by ``cmd_latency`` (the
speed has no servo lag; it enters the MPC's first stage ``tau`` late, a position error of
``tau`` x the speed change over one step, <= 4 mm at the 0.5 m/s^2 ramp).
"""

from __future__ import annotations

import math

import numpy as np

from twin.state import IOMEGA, IPSI, IX, IY, IZETA

_SUBSTEPS = 4  # integration steps over one compensation interval (<= 0.05 s each at the defaults)


def _shift(x: np.ndarray, inputs_at, t0_s: float, t1_s: float, wheelbase_m: float, rows: tuple[int, ...]) -> None:
    """Integrate the kinematic rows ``rows`` of state x (in place) from t0 to t1 (relative times);
    ``inputs_at(tau) -> (v, delta)``."""
    if t1_s <= t0_s:
        return
    h = (t1_s - t0_s) / _SUBSTEPS
    for i in range(_SUBSTEPS):
        v, delta = inputs_at(t0_s + (i + 0.5) * h)
        if IX in rows:
            x[IX] += v * math.cos(x[IPSI]) * h
            x[IY] += v * math.sin(x[IPSI]) * h
            x[IPSI] += v * math.tan(delta) / wheelbase_m * h
        if IZETA in rows:
            x[IZETA] += x[IOMEGA] * h


def compensate_history(
    x_hist: np.ndarray,
    u_hist: np.ndarray,
    dt_s: float,
    wheelbase_m: float,
    pose_latency_s: float,
    imu_latency_s: float,
    cmd_latency_s: float,
    steer_lag_s: float = 0.0,
) -> np.ndarray:
    """The measured history ``x_hist (n_f+1, 5)`` (frame i at t_{k-n_f+i}) shifted to the instants its
    commands act (module docstring). ``u_hist (n_f, 2)`` are u_{k-n_f}..u_{k-1}; the command before
    the oldest is taken equal to it. ``steer_lag_s``: the steering servo's time constant, treated
    as a dead time on the steering (module docstring). All latencies 0 returns a copy."""
    x_hist = np.array(x_hist, dtype=np.float64)
    u = np.asarray(u_hist, dtype=np.float64).reshape(-1, 2)
    n = x_hist.shape[0]
    steer_lag_s = max(float(steer_lag_s), 0.0)
    if pose_latency_s <= 0.0 and imu_latency_s <= 0.0 and cmd_latency_s <= 0.0 and steer_lag_s <= 0.0:
        return x_hist
    steer_delay_s = cmd_latency_s + steer_lag_s  # when a steering command acts (dead-time view of the lag)

    def command(i: int, tau: float, delay_s: float) -> np.ndarray:
        # the command acting at relative time tau < delay (tau = 0 is t_j): u_m acts over
        # [t_m + delay, t_{m+1} + delay), so m = j - ceil((delay - tau) / dt); u_hist[i - 1] is u_{j-1}
        idx = i - int(math.ceil((delay_s - tau) / dt_s))
        return u[min(max(idx, 0), u.shape[0] - 1)]

    for i in range(n):

        def inputs_at(tau: float, i: int = i) -> tuple[float, float]:
            if u.shape[0] == 0:
                return 0.0, 0.0
            return float(command(i, tau, cmd_latency_s)[0]), float(command(i, tau, steer_delay_s)[1])

        _shift(x_hist[i], inputs_at, -pose_latency_s, steer_delay_s, wheelbase_m, (IX,))
        _shift(x_hist[i], inputs_at, -imu_latency_s, steer_delay_s, wheelbase_m, (IZETA,))
    return x_hist


__all__ = ["compensate_history"]
