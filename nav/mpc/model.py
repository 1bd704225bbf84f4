"""Symbolic prediction model of the MPC: the hybrid model (eq. 3-5) with the history lifted into the state.

Eq. 7b-c fix the first n_f + 1 states and inputs to the measured history. Instead of carrying
those as constrained decision variables, the history is *lifted* into the state (ACADOS style):

    xi_k = [x_k (5),  frame_{k-n_f}, ..., frame_{k-1}]           (5 + 4 n_f = 17 for n_f = 3)
    frame_j = (theta_j, omega_j, v_j, delta_j)                   (training.features layout)

so that the MLP feature ``z_k = [frame_{k-n_f}, ..., frame_{k-1}, (theta_k, omega_k, u_k)]``
is a function of (xi_k, u_k) only, and the lifted transition (eq. 7d)

    x_{k+1}      = f(xi_k, u_k) + lambda_e(k) e(xi_k, u_k)        (eq. 4, 5, 8)
    frames_{k+1} = [frame_{k-n_f+1}, ..., frame_{k-1}, (theta_k, omega_k, v_k, delta_k)]

is Markov. xi_0 is built from the measured history (7b-c are then satisfied by construction), and
the last lifted frame holds u_{k-1}, which the input-rate cost and rate bounds need.

theta = psi - zeta is used unwrapped-difference here; the lifting shifts zeta by a multiple of
2 pi so that psi - zeta equals the wrapped hitch angle (twin.state.hitch_angle).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from training.features import FDELTA, FOMEGA, FRAME_DIM, FTHETA, FV
from twin.geometry import trailer_circles, vehicle_circles
from twin.params import SystemParams
from twin.state import IDELTA, INPUT_DIM, IOMEGA, IPSI, IV, IX, IY, IZETA, STATE_DIM


@dataclass(frozen=True)
class LiftedLayout:
    """Index map of the lifted state ``xi`` (no hard-coded slices elsewhere)."""

    n_f: int

    @property
    def nx(self) -> int:
        return STATE_DIM + FRAME_DIM * self.n_f

    @property
    def nu(self) -> int:
        return INPUT_DIM

    def frame(self, j: int) -> slice:
        """Lifted frame j (0 = oldest = k - n_f, n_f - 1 = newest = k - 1)."""
        start = STATE_DIM + FRAME_DIM * j
        return slice(start, start + FRAME_DIM)

    def prev_input(self, back: int = 1) -> list[int]:
        """Indices of (v_{k-back}, delta_{k-back}) in xi_k (back = 1: the newest lifted frame)."""
        if not 1 <= back <= self.n_f:
            raise ValueError(f"the lifted state keeps the last {self.n_f} inputs, not u_(k-{back})")
        s = self.frame(self.n_f - back).start
        out = [0] * INPUT_DIM
        out[IV], out[IDELTA] = s + FV, s + FDELTA
        return out

    def lift(self, x_hist: np.ndarray, u_hist: np.ndarray) -> np.ndarray:
        """xi_0 from the measured history: x_hist (n_f+1, 5) oldest first, u_hist (n_f, 2) =
        u_{t-n_f} .. u_{t-1} (the inputs applied with x_{t-n_f} .. x_{t-1})."""
        x_hist = np.asarray(x_hist, dtype=float)
        u_hist = np.asarray(u_hist, dtype=float)
        xi = np.zeros(self.nx)
        x0 = x_hist[-1].copy()
        # make psi - zeta the wrapped hitch angle (eq. 4 features use the wrapped theta)
        d = x0[IPSI] - x0[IZETA]
        x0[IZETA] += d - (np.mod(d + np.pi, 2.0 * np.pi) - np.pi)
        xi[:STATE_DIM] = x0
        for j in range(self.n_f):
            xs, us = x_hist[j], u_hist[j]
            th = xs[IPSI] - xs[IZETA]
            fr = np.zeros(FRAME_DIM)
            fr[FTHETA] = np.mod(th + np.pi, 2.0 * np.pi) - np.pi
            fr[FOMEGA] = xs[IOMEGA]
            fr[FV] = us[IV]
            fr[FDELTA] = us[IDELTA]
            xi[self.frame(j)] = fr
        return xi


def _frame_sym(theta, omega, u) -> list:
    fr = [None] * FRAME_DIM
    fr[FTHETA], fr[FOMEGA], fr[FV], fr[FDELTA] = theta, omega, u[IV], u[IDELTA]
    return fr


def _as_sx(f: ca.Function) -> ca.Function:
    return f.expand() if f.is_a("MXFunction") else f


@dataclass(frozen=True)
class BodyCircles:
    """Covering circles (eq. 9-10) read from twin.geometry / SystemParams."""

    vehicle_offsets_m: tuple[float, ...]
    vehicle_radius_m: float
    trailer_offsets_m: tuple[float, ...]
    trailer_radius_m: float

    @staticmethod
    def from_params(params: SystemParams, n_vehicle: int, n_trailer: int) -> BodyCircles:
        vc = vehicle_circles(params, n_vehicle)
        tc = trailer_circles(params, n_trailer)
        return BodyCircles(
            tuple(float(o) for o in vc.offsets_m),
            float(vc.radius_m),
            tuple(float(o) for o in tc.offsets_m),
            float(tc.radius_m),
        )

    @property
    def n(self) -> int:
        return len(self.vehicle_offsets_m) + len(self.trailer_offsets_m)


class TrailerModel:
    """CasADi SX expressions of the lifted hybrid model for one SystemParams and MLP pair."""

    def __init__(
        self, params: SystemParams, f_omega: ca.Function, e_omega: ca.Function, n_w: int, n_f: int, dt_s: float
    ) -> None:
        self.params = params
        self.layout = LiftedLayout(n_f)
        self.dt_s = float(dt_s)
        self.n_w = int(n_w)
        nz = FRAME_DIM * (n_f + 1)
        self.f_omega = _as_sx(f_omega)
        self.e_omega = _as_sx(e_omega)
        if self.f_omega.size1_in(0) * self.f_omega.size2_in(0) != nz:
            raise ValueError(f"f_omega takes {self.f_omega.size_in(0)}, expected {nz} features (n_f={n_f})")
        if self.e_omega.n_in() != 2 or self.e_omega.numel_in(1) != self.n_w:
            raise ValueError(f"e_omega must be (z, w) with w of length n_w={self.n_w}")

    # -- eq. 4-5 with the lifted history ------------------------------------------------------------
    def features(self, xi, u):
        lay = self.layout
        frames = [xi[lay.frame(j)] for j in range(lay.n_f)]
        theta = xi[IPSI] - xi[IZETA]
        cur = ca.vertcat(*_frame_sym(theta, xi[IOMEGA], u))
        return ca.vertcat(*frames, cur)

    def step(self, xi, u, lam_e, w, kin=0.0):
        """Lifted transition xi_{k+1} (eq. 7d). ``kin`` in [0, 1] blends the omega row from the
        learned model (0, eq. 4-5) to the kinematic rigid-axle trailer (1, :meth:`kinematic_omega`),
        the model of a reverse segment (the MLPs never saw v < 0); the Ackermann rows are the same."""
        p = self.params
        dt = self.dt_s
        z = self.features(xi, u)
        omega_learned = self.f_omega(z) + lam_e * self.e_omega(z, w)  # eq. 7d, 8
        x = [None] * STATE_DIM
        v, delta = u[IV], u[IDELTA]
        x[IX] = xi[IX] + v * ca.cos(xi[IPSI]) * dt  # eq. 4
        x[IY] = xi[IY] + v * ca.sin(xi[IPSI]) * dt
        x[IPSI] = xi[IPSI] + v * ca.tan(delta) * dt / p.wheelbase_m
        x[IZETA] = xi[IZETA] + xi[IOMEGA] * dt
        omega_kin = self.kinematic_omega(x[IPSI] - x[IZETA], u)
        x[IOMEGA] = (1.0 - kin) * omega_learned + kin * omega_kin
        lay = self.layout
        frames = [xi[lay.frame(j)] for j in range(1, lay.n_f)]
        if lay.n_f > 0:
            frames.append(ca.vertcat(*_frame_sym(xi[IPSI] - xi[IZETA], xi[IOMEGA], u)))
        return ca.vertcat(*x, *frames)

    def kinematic_omega(self, theta, u):
        """Trailer yaw rate of the kinematic rigid-axle trailer (no side slip at its axle):

            omega_zeta = (v sin(theta) - l_fh omega_psi cos(theta)) / l_pivot,  omega_psi = v tan(delta) / l

        (the hitch point's velocity across the tow bar over the hitch-to-axle distance
        ``SystemParams.l_pivot_m``; nav.planner.trailer has the same model per unit arc length). It
        holds for either sign of v; in reverse the ``sin(theta)`` term makes the hitch angle grow.
        The step evaluates it at theta_{k+1} with u_k held (the yaw rate the trailer has at t_{k+1})."""
        p = self.params
        omega_psi = u[IV] * ca.tan(u[IDELTA]) / p.wheelbase_m
        return (u[IV] * ca.sin(theta) - p.l_fh_m * omega_psi * ca.cos(theta)) / p.l_pivot_m

    def omega_row(self) -> int:
        """Row of xi_{k+1} that the MLPs produce (all others are the Ackermann rows or shifts)."""
        return IOMEGA

    # -- geometry (Sec. III, eq. 9-10) ----------------------------------------------------------------
    def trailer_point(self, xi):
        p = self.params
        ex_psi = ca.vertcat(ca.cos(xi[IPSI]), ca.sin(xi[IPSI]))
        ex_zeta = ca.vertcat(ca.cos(xi[IZETA]), ca.sin(xi[IZETA]))
        xf = ca.vertcat(xi[IX], xi[IY])
        return xf - p.l_fh_m * ex_psi - p.l_hr_m * ex_zeta

    def pivot_point(self, xi):
        """The trailer's no-slip point (its rigid axle, ``SystemParams.l_pivot_m`` behind the hitch):
        the point a reverse segment tracks (it leads when backing up)."""
        p = self.params
        ex_psi = ca.vertcat(ca.cos(xi[IPSI]), ca.sin(xi[IPSI]))
        ex_zeta = ca.vertcat(ca.cos(xi[IZETA]), ca.sin(xi[IZETA]))
        return ca.vertcat(xi[IX], xi[IY]) - p.l_fh_m * ex_psi - p.l_pivot_m * ex_zeta

    def circle_centres(self, xi, circles: BodyCircles):
        """[(centre (2,), radius), ...] vehicle circles first, then trailer circles."""
        e_psi = ca.vertcat(ca.cos(xi[IPSI]), ca.sin(xi[IPSI]))
        e_zeta = ca.vertcat(ca.cos(xi[IZETA]), ca.sin(xi[IZETA]))
        xf = ca.vertcat(xi[IX], xi[IY])
        xr = self.trailer_point(xi)
        out = [(xf + o * e_psi, circles.vehicle_radius_m) for o in circles.vehicle_offsets_m]
        out += [(xr + o * e_zeta, circles.trailer_radius_m) for o in circles.trailer_offsets_m]
        return out

    def hitch_angle(self, xi):
        return xi[IPSI] - xi[IZETA]

    def yaw_rate(self, u):
        """omega_psi = v tan(delta) / l (7g)."""
        return u[IV] * ca.tan(u[IDELTA]) / self.params.wheelbase_m
