"""The planner's kinematic trailer: an off-axle hitch towing a trailer that does not slip sideways at its
reference point. It is a planning approximation of the real trailers (castors, sliding boxes), used
to keep the swept space of the trailer collision-free and the hitch angle inside its limit; the MPC
tracks with the learned model (eq. 4).

With the hitch ``x_h = x_f - l_fh e_psi`` and ``x_r = x_h - l_hr e_zeta`` (Sec. III), no lateral
velocity at ``x_r`` gives ``omega_zeta = (v sin theta - l_fh omega_psi cos theta) / l_hr`` with
``omega_psi = v kappa`` (kappa = tan(delta)/l). Per unit of signed arc length of the rear axle
(``ds = v dt``): ``dtheta/ds = kappa - (sin theta - l_fh kappa cos theta) / l_hr``, which depends on
theta and kappa only: the same arc from any pose with the same hitch angle moves theta identically.
The same equation holds in reverse (v < 0, s decreasing): there the ``-sin(theta)/l_hr`` term
makes the hitch angle grow instead of decay (the trailer jackknifes unless steered), which is why the
planner checks the hitch limit at every sample of a reverse primitive. For a rigid-axle trailer the
no-slip point is the axle (``SystemParams.l_pivot_m``), exactly; for castor trailers it is only an
approximation, valid forward, so only rigid-axle trailers are ever planned in reverse.
"""

from __future__ import annotations

import math

import numpy as np


def dtheta_ds(theta, kappa, l_fh_m: float, l_hr_m: float):
    return kappa - (np.sin(theta) - l_fh_m * kappa * np.cos(theta)) / l_hr_m


def theta_along_arc(
    theta0: float, kappa: float, s_m: np.ndarray, l_fh_m: float, l_hr_m: float, max_substep_m: float = 0.05
) -> np.ndarray:
    """Hitch angle at arc lengths ``s_m`` (increasing, >= 0) along one constant-curvature segment."""
    s_m = np.asarray(s_m, dtype=float)
    if kappa == 0.0:
        # dtheta/ds = -sin(theta)/l_hr  ->  tan(theta/2) = tan(theta0/2) exp(-s/l_hr)
        return 2.0 * np.arctan(math.tan(0.5 * theta0) * np.exp(-s_m / l_hr_m))
    out = np.empty_like(s_m)
    th, s_now = float(theta0), 0.0
    a, b, c = kappa, l_fh_m * kappa / l_hr_m, 1.0 / l_hr_m

    def f(t: float) -> float:
        return a + b * math.cos(t) - c * math.sin(t)

    for i, s_target in enumerate(s_m):
        while s_now < s_target - 1e-12:  # classic RK4 with substeps <= max_substep_m
            h = min(max_substep_m, s_target - s_now)
            k1 = f(th)
            k2 = f(th + 0.5 * h * k1)
            k3 = f(th + 0.5 * h * k2)
            k4 = f(th + h * k3)
            th += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
            s_now += h
        out[i] = th
    return out


class PrimitiveThetaTable:
    """theta(theta0, s_k) along each lattice primitive, tabulated once over theta0 in [-pi, pi].

    ``s_samples_m`` (n_samp,) arc lengths (> 0) along each primitive; ``signs`` (n_prim,) +1 for a
    forward primitive, -1 for a reverse one (its samples lie at ``-s``); None: all forward.
    ``lookup(theta0)`` -> ``(n_prim, n_samp)`` by linear interpolation in theta0 (0.25 deg grid, so the
    interpolation error is far below the hitch margin)."""

    def __init__(
        self,
        kappas: np.ndarray,
        s_samples_m: np.ndarray,
        l_fh_m: float,
        l_hr_m: float,
        n_theta: int = 1441,
        signs: np.ndarray | None = None,
    ) -> None:
        self.theta_grid = np.linspace(-math.pi, math.pi, n_theta)
        self.dtheta = self.theta_grid[1] - self.theta_grid[0]
        table = np.empty((n_theta, len(kappas), len(s_samples_m)))
        # vectorised RK4 over all theta0 at once, per primitive
        sg = np.ones(len(kappas)) if signs is None else np.asarray(signs, dtype=float)
        for p, kappa in enumerate(kappas):
            th = self.theta_grid.copy()
            s_now = 0.0
            for k, s_target in enumerate(s_samples_m):
                while s_now < s_target - 1e-12:
                    step = min(0.02, s_target - s_now)
                    h = sg[p] * step  # signed: a reverse primitive integrates towards negative s
                    k1 = dtheta_ds(th, kappa, l_fh_m, l_hr_m)
                    k2 = dtheta_ds(th + 0.5 * h * k1, kappa, l_fh_m, l_hr_m)
                    k3 = dtheta_ds(th + 0.5 * h * k2, kappa, l_fh_m, l_hr_m)
                    k4 = dtheta_ds(th + h * k3, kappa, l_fh_m, l_hr_m)
                    th = th + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
                    s_now += step
                table[:, p, k] = th
        self.table = table

    def lookup(self, theta0: float) -> np.ndarray:
        u = (theta0 + math.pi) / self.dtheta
        i = min(max(int(u), 0), len(self.theta_grid) - 2)
        w = u - i
        return (1.0 - w) * self.table[i] + w * self.table[i + 1]
