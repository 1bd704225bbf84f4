"""Castor tyres with lateral compliance and a relaxation length: a straight-tangent (von Schlippe) point contact.

Pacejka, *Tire and Vehicle Dynamics*, 3rd ed. 2012, sec. 5.3-5.4 (stretched string, straight-tangent
approximation) and sec. 7.2 (first-order "single contact point" tyre). Each castor of a trailer carries, between
its fork and its wheel, a **tread** body ``castor_*_tread`` with two joints:

- ``castor_*_tyre_lateral``: a slide along the axle; its coordinate ``v_1`` is the lateral deflection of the
  contact point against the wheel plane; its ``stiffness`` is the tyre's lateral carcass stiffness ``C_Fy`` (N/m)
  and its ``damping`` the carcass damping;
- ``castor_*_tyre_yaw``: a hinge about the vertical through the wheel centre; its angle ``psi`` is the direction of
  the deflected contact line against the wheel plane.

The wheel (spin joint, sphere tyre) hangs below the tread and keeps MuJoCo's ordinary frictional contact: it rolls
up paver edges as before, its friction is Coulomb with the load-sensitive coefficient of ``twin.castors``
(``mu(N)``, refreshed from the actual contact load), and a wheel in the air carries no force. The joint equality
``castor_*_tyre_tilt`` ties the two: ``psi = -sgn(V_x) v_1 / sigma`` (the straight tangent: the contact line
leaves the leading edge of the patch at the slope ``v_1 / sigma``; which edge leads depends on the rolling
direction). The wheel rolls without lateral slip along ``psi``, so with ``alpha`` the slip angle of the wheel plane
and ``s`` the distance rolled,

    dv_1/dt = V_x (alpha + psi)   =>   sigma dv_1/ds + v_1 = sigma alpha          (Pacejka eq. (7.3))

and the lateral force ``F_y = C_Fy v_1`` builds up over the distance ``sigma`` after a step in slip angle, at
every speed, to the steady ``F_y = C_Fa alpha`` with the cornering stiffness ``C_Fa = C_Fy sigma``. Nothing in it
depends on time: the relaxation is over distance by construction (the rolling contact does the integration).
Friction saturation is the contact's own friction cone (``|F| <= mu N``: the wheel slides).

Load dependence (:class:`TyreLaw`): the cornering stiffness follows the Magic Formula's load law (Pacejka eq.
(4.E25), camber 0) ``C_Fa(N) = p_Ky1 N_ref sin(2 atan(N / (p_Ky2 N_ref)))`` with ``C_Fy`` constant, so
``sigma(N) = C_Fa(N) / C_Fy`` grows with load as Pacejka (sec. 7.2) describes for real tyres.
:class:`TiltRefresh` writes ``-tanh(V_x / V_SIGN_M_S) / sigma(N)`` into the equality's polynomial at the
twin's low-level rate (50 Hz): ``V_x`` = spin rate x radius, ``N`` = the tyre's static load for the current payload
and its position (the instantaneous load drops to 0 whenever a wheel skips over a paver edge, and 1 / sigma with
it would grow without bound; the tyre's friction mu(N) does follow the actual load, ``twin.castors``). Below
``V_SIGN_M_S`` the tilt fades out (a standing tyre is a lateral spring).

Shimmy (Pacejka sec. 6.2, von Schlippe): a wheel trailing by ``e`` behind a rigid swivel (yaw inertia I) on this
tyre, linearised, ``(I sigma / V) s^3 + I s^2 + (e^2 C_Fa / V) s + e C_Fa = 0``; Routh-Hurwitz: stable at every
speed iff ``e > sigma`` (swivel damping and dry friction only add margin). :func:`shimmy_margin_m` is ``e - sigma``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin import names as tn

V_SIGN_M_S = 0.02  # rolling speed over which the straight tangent's leading edge swaps (tanh scale)
SIGMA_MIN_M = 0.005  # shortest string: a tyre that just lost its load keeps a bounded tilt gain 1 / sigma


@dataclass(frozen=True)
class TyreLaw:
    """Cornering stiffness load law of the castor tyres (the trailer MJCF's numbers)."""

    p_ky1: float
    p_ky2: float
    ref_load_n: float

    def cornering_stiffness_n_rad(self, load_n: np.ndarray) -> np.ndarray:
        """C_Fa(N) (N/rad), Pacejka eq. (4.E25) with camber 0."""
        n = np.maximum(np.asarray(load_n, float), 0.0)
        return self.p_ky1 * self.ref_load_n * np.sin(2.0 * np.arctan(n / (self.p_ky2 * self.ref_load_n)))


def tyre_law(m: mujoco.MjModel) -> TyreLaw:
    return TyreLaw(
        p_ky1=tn.numeric(m, tn.NUM_TYRE_CORNERING_FACTOR, 0.0),
        p_ky2=tn.numeric(m, tn.NUM_TYRE_CORNERING_LOAD_FACTOR, 1.0),
        ref_load_n=tn.numeric(m, tn.NUM_ROLLING_REF_LOAD, 100.0),
    )


@dataclass(frozen=True)
class CastorTyres:
    """The trailer's compliant castor tyres, as index arrays (positions in TrailerWheels, dofs, equalities)."""

    wheel_index: np.ndarray  # position of each tyre in TrailerWheels.tyre_geoms
    spin_dof: np.ndarray
    radius_m: np.ndarray
    lateral_dof: np.ndarray  # the tread's slide (v_1)
    yaw_dof: np.ndarray  # the tread's hinge (psi)
    tilt_eq: np.ndarray  # the equality psi = c v_1
    lateral_stiffness_n_m: np.ndarray  # C_Fy (the slide's stiffness)
    trail_m: np.ndarray  # e: swivel axis to wheel centre, horizontal
    law: TyreLaw

    def relaxation_length_m(self, load_n: np.ndarray) -> np.ndarray:
        """sigma = C_Fa(N) / C_Fy of each tyre for its load (N)."""
        return self.law.cornering_stiffness_n_rad(load_n) / self.lateral_stiffness_n_m

    def cornering_stiffness_n_rad(self, load_n: np.ndarray) -> np.ndarray:
        return self.law.cornering_stiffness_n_rad(load_n)

    def tilt_sigma_m(self, load_n: np.ndarray) -> np.ndarray:
        """sigma(N) of each tyre, at least SIGMA_MIN_M: the string length the tilt equality uses."""
        return np.maximum(self.relaxation_length_m(load_n), SIGMA_MIN_M)

    def reset(self, m: mujoco.MjModel) -> None:
        """At rest: no tilt (the tyres are lateral springs until they roll)."""
        m.eq_data[self.tilt_eq, 1] = 0.0


class TiltRefresh:
    """Writes each tilt equality's coefficient ``-tanh(V_x / V_SIGN_M_S) / sigma`` (``V_x`` = spin rate x radius,
    ``sigma``: :meth:`CastorTyres.tilt_sigma_m` of the static loads) for one model; runs at the low-level rate.

    The products and quotients are Python floats (the same IEEE operations as the numpy expression on arrays), the
    tanh stays numpy's (its SIMD tanh may differ from ``math.tanh`` in the last bit), and the coefficients are
    divided straight into ``eq_data`` through a view when the equalities are consecutive (they are in every trailer
    MJCF): ``t / -sigma`` is ``-t / sigma`` exactly (IEEE division is sign-symmetric). Three numpy calls instead
    of seven on 2-4-element arrays."""

    def __init__(self, m: mujoco.MjModel, tyres: CastorTyres, sigma_m: np.ndarray) -> None:
        self._spin: list[int] = tyres.spin_dof.tolist()
        self._radius: list[float] = tyres.radius_m.tolist()
        self._neg_sigma = -np.asarray(sigma_m, dtype=float)
        eq = tyres.tilt_eq
        col = m.eq_data[:, 1]  # view (an MjModel's arrays keep their memory for its lifetime)
        consecutive = len(eq) > 0 and eq.tolist() == list(range(int(eq[0]), int(eq[0]) + len(eq)))
        self._out: np.ndarray | None = col[int(eq[0]) : int(eq[0]) + len(eq)] if consecutive else None
        self._col, self._eq = col, eq

    def refresh(self, d: mujoco.MjData) -> None:
        """Write the coefficients for the spin rates in ``d`` now."""
        qvel = d.qvel
        x = np.array([qvel.item(j) * r / V_SIGN_M_S for j, r in zip(self._spin, self._radius, strict=True)])
        np.tanh(x, out=x)
        if self._out is not None:
            np.divide(x, self._neg_sigma, out=self._out)
        else:
            self._col[self._eq] = x / self._neg_sigma


def _joint(m: mujoco.MjModel, name: str) -> int:
    try:
        return int(m.joint(name).id)
    except KeyError:
        return -1


def castor_tyres(m: mujoco.MjModel, tyre_geoms: tuple[int, ...], spin_dofs: tuple[int, ...]) -> CastorTyres:
    """The tyres among ``tyre_geoms`` whose wheel hangs from a tread body with the two joints and the equality
    (names ``<wheel>`` -> ``<castor>_tread`` with ``<castor>_tyre_lateral``, ``<castor>_tyre_yaw`` and the
    equality ``<castor>_tyre_tilt``, ``<castor>`` = the wheel body's name without ``_wheel``)."""
    eq_names = {m.equality(i).name: i for i in range(m.neq)}
    rows: list[tuple[int, int, float, int, int, int, float, float]] = []
    for i, g in enumerate(tyre_geoms):
        b = int(m.geom_bodyid[g])
        name = m.body(b).name
        if not name.endswith("_wheel"):
            continue
        castor = name.removesuffix("_wheel")
        lat, yaw = _joint(m, castor + "_tyre_lateral"), _joint(m, castor + "_tyre_yaw")
        eq = eq_names.get(castor + "_tyre_tilt", -1)
        if min(lat, yaw) < 0:
            continue
        if eq < 0 or m.eq_obj1id[eq] != yaw or m.eq_obj2id[eq] != lat:
            raise ValueError(f"castor tyre {name}: needs the joint equality {castor}_tyre_tilt (yaw = c * lateral)")
        tread = int(m.jnt_bodyid[lat])
        fork = int(m.body_parentid[tread])
        trail = float(np.linalg.norm(m.body_pos[tread][:2])) if fork > 0 else 0.0
        rows.append(
            (
                i,
                spin_dofs[i],
                float(m.geom_size[g, 0]),
                int(m.jnt_dofadr[lat]),
                int(m.jnt_dofadr[yaw]),
                eq,
                float(m.jnt_stiffness[lat]),
                trail,
            )
        )
    cols = list(zip(*rows, strict=True)) if rows else [()] * 8
    ints = [np.array(c, dtype=int) for c in (cols[0], cols[1])]
    return CastorTyres(
        wheel_index=ints[0],
        spin_dof=ints[1],
        radius_m=np.array(cols[2], dtype=float),
        lateral_dof=np.array(cols[3], dtype=int),
        yaw_dof=np.array(cols[4], dtype=int),
        tilt_eq=np.array(cols[5], dtype=int),
        lateral_stiffness_n_m=np.array(cols[6], dtype=float),
        trail_m=np.array(cols[7], dtype=float),
        law=tyre_law(m),
    )


def shimmy_margin_m(tyres: CastorTyres, load_n: np.ndarray) -> np.ndarray:
    """e - sigma per castor tyre (> 0: no shimmy at any speed, Routh-Hurwitz in the module doc)."""
    return tyres.trail_m - tyres.relaxation_length_m(load_n)
