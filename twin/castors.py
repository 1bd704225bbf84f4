"""Load-dependent dry friction of the trailer's wheels (castor swivels, rolling resistance) and tyre friction.

Real castors are Coulomb devices, not viscous ones. For a wheel carrying the normal load N:

- swivel bearing: ``tau_s = tau_0 + mu_b r_b N`` whatever the swivel rate: a load-independent part
  ``tau_0`` (seal drag, bearing preload; ``<numeric name="swivel_torque_preload_nm">``) and a
  load-proportional part (ball race, ``<numeric name="swivel_friction_arm_m">`` = mu_b r_b);
- rolling resistance: the hysteresis law of a crowned (point-contact) wheel on a hard floor,
  ``F_rr = C_rr N (N / N_ref)^(e - 1)`` with e = 4/3 (Tabor 1955, sphere / crowned tread; ``e`` is
  ``rolling_resistance_exponent``, ``C_rr`` at ``N_ref`` is ``rolling_resistance`` at
  ``rolling_reference_load_n``), i.e. a torque ``r F_rr`` about the axle;
- load-sensitive tyre friction: ``mu(N) = mu_floor (1 + p (N / N_ref - 1))`` clipped to [0.7, 1.2] x
  mu_floor, with ``p = friction_load_sensitivity`` (Pacejka's p_Dy2 form; negative: a harder-pressed
  tread grips relatively less).

``tau_s`` and ``r F_rr`` go into ``dof_frictionloss`` of the swivel and wheel-spin joints (MuJoCo's joint
dry friction: one constraint row per joint). ``N`` is each tyre's **actual contact normal force**,
read from the contacts once per control step (10 Hz) by :class:`WheelLoads` (``Twin.step``): loads
transferred in braking, turning or over bumps change the friction from the next control step on.
Until the first refresh (and for ``twin info``) the static loads are used: the normal forces after the
rig has settled at rest on a flat floor, computed on a scratch ``MjData`` far away from the arena
(x = -1000 m: the flat floor or the bumpy scene's safety plane; no obstacles), at a fixed floor friction
and with all of these frictions zeroed first, so they depend only on the model and payload.

Castor tyres with lateral compliance and a relaxation length are ``twin.tyre``: :class:`WheelLoads` holds them and
refreshes their straight-tangent coupling at the low-level rate (``refresh_tyres``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin import names as tn
from twin.gap import swivel_friction_scales
from twin.supports import apply_tyre_stiffness
from twin.tyre import TiltRefresh, castor_tyres

SETTLE_S = 1.5  # s at rest before the loads are read (the tyres' vertical modes have decayed)
FAR_X_M = -1000.0  # settle position: outside the arena, on a plane, no obstacles
MU_FACTOR_RANGE = (0.7, 1.2)


@dataclass(frozen=True)
class TrailerWheels:
    """The trailer's wheels: tyre geom, spin dof, swivel dof (-1: rigid wheel) and tyre radius."""

    tyre_geoms: tuple[int, ...]
    spin_dofs: tuple[int, ...]
    swivel_dofs: tuple[int, ...]
    radii_m: tuple[float, ...]


@dataclass(frozen=True)
class CastorLaw:
    """The trailer MJCF's friction numbers (0 / neutral where a trailer has none)."""

    arm_m: float  # mu_b r_b
    preload_nm: float  # tau_0
    c_rr: float  # at ref_load_n
    exponent: float
    ref_load_n: float
    mu_sensitivity: float

    def swivel_torque_nm(self, load_n: np.ndarray) -> np.ndarray:
        return self.preload_nm + self.arm_m * load_n

    def rolling_force_n(self, load_n: np.ndarray) -> np.ndarray:
        n = np.maximum(load_n, 0.0)
        return self.c_rr * n * (n / self.ref_load_n) ** (self.exponent - 1.0)

    def mu_factor(self, load_n: np.ndarray) -> np.ndarray:
        return np.clip(1.0 + self.mu_sensitivity * (load_n / self.ref_load_n - 1.0), *MU_FACTOR_RANGE)


def trailer_wheels(m: mujoco.MjModel, trailer_bodies: tuple[int, ...]) -> TrailerWheels:
    """Every trailer tyre (group-4 geom that is not a skid) with its spin joint and, for castors, its swivel."""
    tset = set(trailer_bodies)
    geoms, spins, swivels, radii = [], [], [], []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if (
            m.geom_group[g] != tn.GROUP_ROBOT_GROUND_CONTACT
            or b not in tset
            or m.geom(g).name.startswith(tn.TRAILER + tn.SKID_GEOM_PREFIX)
        ):
            continue
        spin_j = [
            j
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        ]
        if len(spin_j) != 1:
            continue
        swivel = -1
        parent = int(m.body_parentid[b])
        for _ in range(2):  # the fork: the wheel's parent, or its grandparent above a tyre tread (twin.tyre)
            for j in range(m.body_jntadr[parent], m.body_jntadr[parent] + m.body_jntnum[parent]):
                if m.joint(j).name.startswith(tn.TRAILER + tn.SWIVEL_JOINT_PREFIX):
                    swivel = int(m.jnt_dofadr[j])
            parent = int(m.body_parentid[parent])
        geoms.append(g)
        spins.append(int(m.jnt_dofadr[spin_j[0]]))
        swivels.append(swivel)
        radii.append(float(m.geom_size[g, 0]))
    return TrailerWheels(tuple(geoms), tuple(spins), tuple(swivels), tuple(radii))


def castor_law(m: mujoco.MjModel) -> CastorLaw:
    return CastorLaw(
        arm_m=tn.numeric(m, tn.NUM_SWIVEL_FRICTION_ARM, 0.0),
        preload_nm=tn.numeric(m, tn.NUM_SWIVEL_PRELOAD, 0.0),
        c_rr=tn.numeric(m, tn.NUM_ROLLING_RESISTANCE, 0.0),
        exponent=tn.numeric(m, tn.NUM_ROLLING_EXPONENT, 1.0),
        ref_load_n=tn.numeric(m, tn.NUM_ROLLING_REF_LOAD, 100.0),
        mu_sensitivity=tn.numeric(m, tn.NUM_FRICTION_LOAD_SENSITIVITY, 0.0),
    )


def contact_normal_forces_n(m: mujoco.MjModel, d: mujoco.MjData, geoms: tuple[int, ...]) -> np.ndarray:
    """Sum of the contact normal forces (N) on each of ``geoms`` now (``mujoco.mj_contactForce``'s normal part).

    One array read of the contacts' geom pairs, then mj_contactForce only for the contacts of ``geoms``: with a
    handful of contacts this is cheaper than a numpy pass (and than one MjContact view per contact)."""
    index = {g: k for k, g in enumerate(geoms)}
    loads = np.zeros(len(geoms))
    nc = d.ncon
    if nc == 0 or not index:
        return loads
    f = np.zeros(6)
    for i, (g1, g2) in enumerate(d.contact.geom[:nc].tolist()):
        k = index.get(g2, index.get(g1, -1))
        if k >= 0:
            mujoco.mj_contactForce(m, d, i, f)
            loads[k] += f[0]
    return loads


def settle_at_rest(m: mujoco.MjModel, root_qpos: int, wheel_radius_m: float) -> mujoco.MjData:
    """A scratch MjData with the rig settled at rest on a flat floor (see module doc)."""
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)  # masses may just have changed (payload): stale invweight0 would change the settle
    apply_tyre_stiffness(m)  # the tyres' solref follows invweight0 (twin.supports)
    saved_friction = m.pair_friction.copy()
    m.pair_friction[:, :2] = 1.0  # the floor friction barely moves static loads; fixed so they depend on payload only
    d.qpos[root_qpos : root_qpos + 3] = (FAR_X_M, 0.0, wheel_radius_m + 0.0005)
    mujoco.mj_step(m, d, nstep=round(SETTLE_S / m.opt.timestep))
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)  # cfrc_int: the hitch force on the tow bar
    m.pair_friction[:] = saved_friction
    return d


def static_wheel_loads_n(m: mujoco.MjModel, wheels: TrailerWheels, root_qpos: int, wheel_radius_m: float) -> np.ndarray:
    """Normal force (N) on each trailer tyre with the rig at rest on a flat floor (see module doc)."""
    return contact_normal_forces_n(m, settle_at_rest(m, root_qpos, wheel_radius_m), wheels.tyre_geoms)


def write_wheel_friction(m: mujoco.MjModel, wheels: TrailerWheels, law: CastorLaw, loads_n: np.ndarray) -> None:
    """Swivel and rolling dry friction (N m) of every trailer wheel for the normal loads ``loads_n``."""
    n = np.maximum(loads_n, 0.0)
    fl = m.dof_frictionloss
    fl[list(wheels.spin_dofs)] = np.asarray(wheels.radii_m) * law.rolling_force_n(n)  # F_rr at the contact, x r
    castors = [k for k, s in enumerate(wheels.swivel_dofs) if s >= 0]
    if castors:
        dofs = [wheels.swivel_dofs[k] for k in castors]
        fl[dofs] = law.swivel_torque_nm(n[castors]) * np.array(swivel_friction_scales(m, dofs))  # twin.gap


def apply_castor_friction(
    m: mujoco.MjModel, wheels: TrailerWheels, root_qpos: int, wheel_radius_m: float
) -> np.ndarray:
    """Write swivel and rolling dry friction for the static loads of the current payload; returns the loads (N)."""
    if not wheels.tyre_geoms:
        return np.zeros(0)
    spins, swivels = list(wheels.spin_dofs), [s for s in wheels.swivel_dofs if s >= 0]
    m.dof_frictionloss[spins] = 0.0
    m.dof_frictionloss[swivels] = 0.0
    loads = static_wheel_loads_n(m, wheels, root_qpos, wheel_radius_m)
    write_wheel_friction(m, wheels, castor_law(m), loads)
    return loads


class WheelLoads:
    """Refreshes the trailer wheels' friction from their actual contact loads (called once per control step).

    The per-step work is a few wheels, so it runs on Python floats with the indices resolved once here: cheaper
    than numpy calls on 2-4-element arrays (``write_wheel_friction`` is the same law, for the static loads; the
    transcendental pow stays numpy's, on one array, so the bits are the same). The castor tyres' tilt is refreshed
    at the low-level rate by :class:`twin.tyre.TiltRefresh` (``refresh_tyres``)."""

    def __init__(self, m: mujoco.MjModel, wheels: TrailerWheels, static_loads_n: np.ndarray) -> None:
        self.m = m
        self.wheels = wheels
        self.law = castor_law(m)
        self.static = np.asarray(static_loads_n, float).copy()
        self._loads: list[float] = self.static.tolist()
        self.tyres = castor_tyres(m, wheels.tyre_geoms, wheels.spin_dofs)
        self._tilt_sigma = self.tyres.tilt_sigma_m(self.static[self.tyres.wheel_index])
        self._tilt = TiltRefresh(m, self.tyres, self._tilt_sigma)
        self._index = {g: k for k, g in enumerate(wheels.tyre_geoms)}
        self._fl_dofs = list(wheels.spin_dofs) + [s for s in wheels.swivel_dofs if s >= 0]
        self._castor = [k for k, s in enumerate(wheels.swivel_dofs) if s >= 0]
        self._swivel_scale = swivel_friction_scales(m, [wheels.swivel_dofs[k] for k in self._castor])  # twin.gap
        self._radii: list[float] = [float(r) for r in wheels.radii_m]
        self._f = np.zeros(6)

    @property
    def loads_n(self) -> np.ndarray:
        """The tyre normal loads (N) the friction laws use now (a new array)."""
        return np.array(self._loads)

    def reset(self) -> None:
        self._loads = self.static.tolist()
        self.tyres.reset(self.m)
        if self.wheels.tyre_geoms:
            write_wheel_friction(self.m, self.wheels, self.law, self.static)

    def refresh(self, d: mujoco.MjData, pairs: list[list[int]] | None = None) -> None:
        """Read the tyre loads now and write the friction they imply. ``pairs``: the contacts' geom pairs
        (``d.contact.geom.tolist()``) where the caller has read them already."""
        if not self._index:
            return
        m, index, f, law = self.m, self._index, self._f, self.law
        loads = [0.0] * len(index)
        if pairs is None:
            pairs = d.contact.geom.tolist()  # d.contact holds the d.ncon contacts
        for i, (g1, g2) in enumerate(pairs):  # contact_normal_forces_n, inlined
            k = index.get(g2, index.get(g1, -1))
            if k >= 0:
                mujoco.mj_contactForce(m, d, i, f)
                loads[k] += f.item(0)
        self._loads = loads
        # write_wheel_friction's numbers: CastorLaw.rolling_force_n's operations in its order, on floats but the pow
        n = [max(x, 0.0) for x in loads]
        c_rr, ref = law.c_rr, law.ref_load_n
        shape = (np.array([x / ref for x in n]) ** (law.exponent - 1.0)).tolist()
        fl = m.dof_frictionloss
        for dof, value in zip(
            self._fl_dofs,
            [r * (c_rr * x * q) for r, x, q in zip(self._radii, n, shape, strict=True)]
            + [(law.preload_nm + law.arm_m * n[k]) * f for k, f in zip(self._castor, self._swivel_scale, strict=True)],
            strict=True,
        ):
            fl[dof] = value  # element writes: cheaper than one fancy assignment from a list of 6-8

    def refresh_tyres(self, d: mujoco.MjData) -> None:
        """The castor tyres' straight-tangent coupling for the rolling direction now (twin.tyre)."""
        self._tilt.refresh(d)

    def mu_factors(self) -> list[float]:
        """Load-sensitivity factor of each tyre's friction coefficient for the current loads (CastorLaw.mu_factor)."""
        p, ref = self.law.mu_sensitivity, self.law.ref_load_n
        lo, hi = MU_FACTOR_RANGE
        return [min(max(1.0 + p * (x / ref - 1.0), lo), hi) for x in self._loads]
