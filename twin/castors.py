"""Load-proportional dry friction of the trailer's wheels: castor swivel bearings and rolling resistance.

Real castors are Coulomb devices, not viscous ones:

- a swivel bearing (ball race / kingpin) under the wheel load N resists swivelling with a torque
  ``tau_s = mu_b * r_b * N`` whatever the swivel rate; the trailer MJCF gives the arm
  ``mu_b * r_b`` as ``<numeric name="swivel_friction_arm_m">``;
- a rolling wheel loses ``F_rr = C_rr * N`` (hysteresis of tyre and floor), i.e. a torque
  ``C_rr * r * N`` about its axle whatever its speed; ``<numeric name="rolling_resistance">`` is C_rr.

Both are written into ``dof_frictionloss`` of the swivel and wheel-spin joints (MuJoCo's joint dry
friction: one extra constraint row per joint, a box-constrained force of at most that magnitude).
``N`` is each wheel's *static* load: the normal contact force after the trailer, with its current
payload, has settled at rest on a flat floor. Dynamic load transfer (braking, bumps) is not followed
(frictionloss is a model constant); MuJoCo's condim-6 rolling friction would follow it but costs six
more pyramid rows per contact (see assets/mjcf/flight_case/README.md). Loads are computed on a
scratch ``MjData`` far away from the arena (x = -1000 m: the flat floor, or the bumpy scene's
safety plane; no obstacles), at a fixed floor friction and with all of these frictions zeroed first, so the result depends only on
the model and payload (determinism: same config, same numbers, whatever was applied before).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin import names as N

SETTLE_S = 0.6  # s at rest before the loads are read (the trailer stops bouncing within ~0.3 s)
FAR_X_M = -1000.0  # settle position: outside the arena, on a plane, no obstacles


@dataclass(frozen=True)
class TrailerWheels:
    """The trailer's wheels: tyre geom, spin dof, swivel dof (-1: rigid wheel) and tyre radius."""

    tyre_geoms: tuple[int, ...]
    spin_dofs: tuple[int, ...]
    swivel_dofs: tuple[int, ...]
    radii_m: tuple[float, ...]


def trailer_wheels(m: mujoco.MjModel, trailer_bodies: tuple[int, ...]) -> TrailerWheels:
    """Every trailer tyre (group-4 geom that is not a skid) with its spin joint and, for castors, its swivel."""
    tset = set(trailer_bodies)
    geoms, spins, swivels, radii = [], [], [], []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if (m.geom_group[g] != N.GROUP_ROBOT_GROUND_CONTACT or b not in tset
                or m.geom(g).name.startswith(N.TRAILER + N.SKID_GEOM_PREFIX) or m.body_jntnum[b] != 1):
            continue
        parent = int(m.body_parentid[b])
        swivel = -1
        if m.body_jntnum[parent] == 1:
            j = int(m.body_jntadr[parent])
            if m.joint(j).name.startswith(N.TRAILER + N.SWIVEL_JOINT_PREFIX):
                swivel = int(m.jnt_dofadr[j])
        geoms.append(g)
        spins.append(int(m.jnt_dofadr[m.body_jntadr[b]]))
        swivels.append(swivel)
        radii.append(float(m.geom_size[g, 0]))
    return TrailerWheels(tuple(geoms), tuple(spins), tuple(swivels), tuple(radii))


def _numeric(m: mujoco.MjModel, name: str) -> float:
    try:
        return float(m.numeric(name).data[0])
    except KeyError:
        return 0.0


def static_wheel_loads_n(m: mujoco.MjModel, wheels: TrailerWheels, root_qpos: int, wheel_radius_m: float) -> np.ndarray:
    """Normal force (N) on each trailer tyre with the rig at rest on a flat floor (see module doc)."""
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)  # masses may just have changed (payload): stale invweight0 would change the settle
    saved_friction = m.pair_friction.copy()
    m.pair_friction[:, :2] = 1.0  # the floor friction barely moves static loads; fixed so they depend on payload only
    d.qpos[root_qpos:root_qpos + 3] = (FAR_X_M, 0.0, wheel_radius_m + 0.0005)
    mujoco.mj_step(m, d, nstep=round(SETTLE_S / m.opt.timestep))
    mujoco.mj_forward(m, d)
    m.pair_friction[:] = saved_friction
    index = {g: k for k, g in enumerate(wheels.tyre_geoms)}
    loads = np.zeros(len(wheels.tyre_geoms))
    f = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        for g in (int(c.geom1), int(c.geom2)):
            if g in index:
                mujoco.mj_contactForce(m, d, i, f)
                loads[index[g]] += f[0]
    return loads


def apply_castor_friction(m: mujoco.MjModel, wheels: TrailerWheels, root_qpos: int, wheel_radius_m: float) -> np.ndarray:
    """Write swivel and rolling dry friction (N m) for the current payload; returns the static loads (N)."""
    if not wheels.tyre_geoms:
        return np.zeros(0)
    arm_m = _numeric(m, N.NUM_SWIVEL_FRICTION_ARM)
    c_rr = _numeric(m, N.NUM_ROLLING_RESISTANCE)
    spins, swivels = list(wheels.spin_dofs), [s for s in wheels.swivel_dofs if s >= 0]
    m.dof_frictionloss[spins] = 0.0
    m.dof_frictionloss[swivels] = 0.0
    loads = static_wheel_loads_n(m, wheels, root_qpos, wheel_radius_m)
    for k, (spin, swivel, r) in enumerate(zip(wheels.spin_dofs, wheels.swivel_dofs, wheels.radii_m)):
        m.dof_frictionloss[spin] = c_rr * r * loads[k]  # rolling resistance C_rr N at the contact, times r
        if swivel >= 0:
            m.dof_frictionloss[swivel] = arm_m * loads[k]  # swivel bearing mu_b r_b N
    return loads
