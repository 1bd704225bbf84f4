"""The layout rules a trailer's MJCF must follow because the code relies on them (docs/adding-a-trailer.md,
"The rules the code relies on"). Each rule is a function of the composed, compiled model returning a list
of problems (one line each; empty: the rule holds). ``tests/test_trailer_layout.py`` asserts them for every
trailer and ``python -m twin check-trailer`` reports them, so the rules live here once.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twin import names as tn
from twin.compose import Ids
from twin.tyre import castor_tyres

MJ_GEOM_BOX = 6
# the planner plans within 0.8 of the stop; the hitch stop must leave it room to turn (a quarter turn at most,
# so that the trailer cannot fold onto the vehicle before the stop)
HITCH_LIMIT_RANGE_RAD = (0.3, 0.5 * math.pi)


def footprint_problems(m: mujoco.MjModel, ids: Ids) -> list[str]:
    """One axis-aligned box ``footprint`` in the ``trailer`` body, centred (x, y) on the ``centre`` site,
    behind the hitch (l_hr > 0)."""
    out = []
    fp = m.geom(tn.TRAILER_FOOTPRINT_GEOM)
    centre = m.site(tn.TRAILER_CENTRE_SITE)
    if int(fp.type[0]) != MJ_GEOM_BOX:
        out.append("geom footprint: must be a box")
    if int(m.geom_bodyid[fp.id]) != ids.trailer_body:
        out.append("geom footprint: must sit in the body trailer")
    if int(m.site_bodyid[centre.id]) != ids.trailer_body:
        out.append("site centre: must sit in the body trailer")
    if not np.allclose(fp.pos[:2], centre.pos[:2], atol=1e-9):
        out.append(f"geom footprint at x, y = {_xy(fp.pos)} m is not centred on site centre at {_xy(centre.pos)} m")
    if not np.allclose(fp.quat, [1, 0, 0, 0]):
        out.append("geom footprint: must be axis-aligned with the tow bar (no quat/euler)")
    if not centre.pos[0] < 0.0:
        out.append(f"site centre: x = {centre.pos[0]:g} m must be behind the hitch (x < 0)")
    return out


def axle_problems(m: mujoco.MjModel, ids: Ids) -> list[str]:
    """Two rigid wheels (fixed to ``trailer``, symmetric about the centre line) with a site ``axle`` at their
    midpoint behind the footprint centre; no rigid wheel: no ``axle`` site."""
    w = ids.trailer_wheels
    rigid = [g for g, sw in zip(w.tyre_geoms, w.swivel_dofs, strict=True) if sw < 0]
    try:
        axle = m.site(tn.TRAILER_AXLE_SITE)
    except KeyError:
        axle = None
    if not rigid:
        return [] if axle is None else ["site axle: a trailer without rigid wheels has none (the pivot is site centre)"]
    if len(rigid) != 2:
        return [f"{len(rigid)} rigid wheels: the planner's kinematic trailer needs two (one axle) or none"]
    bodies = [int(m.geom_bodyid[g]) for g in rigid]
    out = [
        f"rigid wheel body {m.body(b).name}: must hang directly under the body trailer"
        for b in bodies
        if int(m.body_parentid[b]) != ids.trailer_body
    ]
    xy = np.array([m.body_pos[b][:2] for b in bodies])
    if abs(xy[0, 1] + xy[1, 1]) > 1e-9:
        out.append(f"rigid wheels at y = {xy[0, 1]:g}, {xy[1, 1]:g} m: not symmetric about the centre line")
    if axle is None:
        return [*out, f"site axle: missing; put it at the rigid wheels' midpoint x = {xy[:, 0].mean():g}, y = 0"]
    if not np.allclose(axle.pos[:2], [xy[:, 0].mean(), 0.0], atol=1e-9):
        out.append(f"site axle at x, y = {_xy(axle.pos)} m is not the rigid wheels' midpoint ({xy[:, 0].mean():g}, 0)")
    centre = m.site(tn.TRAILER_CENTRE_SITE)
    if not -axle.pos[0] > -centre.pos[0]:
        out.append("site axle: must be behind the footprint centre (site centre)")
    return out


def castor_problems(m: mujoco.MjModel, ids: Ids) -> list[str]:
    """A castor wheel (or its tyre's tread body) hangs from a body directly under ``trailer`` whose one joint is
    a hinge ``swivel_*`` with axis z."""
    out = []
    w = ids.trailer_wheels
    for g, sw in zip(w.tyre_geoms, w.swivel_dofs, strict=True):
        if sw < 0:
            continue
        b = int(m.geom_bodyid[g])
        castor = int(m.body_parentid[b])
        if m.body(castor).name.endswith("_tread"):
            if m.body_jntnum[castor] != 2:
                out.append(f"tread body {m.body(castor).name}: needs exactly the two tyre joints (lateral, yaw)")
            castor = int(m.body_parentid[castor])
        name = m.body(castor).name
        if int(m.body_parentid[castor]) != ids.trailer_body:
            out.append(f"castor body {name}: must hang directly under the body trailer")
        j = int(m.body_jntadr[castor])
        if j < 0 or not m.joint(j).name.startswith(tn.TRAILER + tn.SWIVEL_JOINT_PREFIX):
            out.append(f"castor body {name}: its joint must be a hinge named swivel_*")
        elif not np.allclose(m.jnt_axis[j], [0, 0, 1]):
            out.append(f"joint {m.joint(j).name}: the swivel axis must be z")
    return out


def shimmy_problems(m: mujoco.MjModel, ids: Ids) -> list[str]:
    """Compliant castor tyres: the largest relaxation length sigma_max = p_Ky1 N_ref / C_Fy (at any load) is
    shorter than the castor's trail e (twin.tyre: no shimmy at any speed iff e > sigma)."""
    w = ids.trailer_wheels
    ty = castor_tyres(m, w.tyre_geoms, w.spin_dofs)
    out = []
    for k in range(len(ty.wheel_index)):
        sigma_max = ty.law.p_ky1 * ty.law.ref_load_n / float(ty.lateral_stiffness_n_m[k])
        e = float(ty.trail_m[k])
        if not sigma_max < e:
            name = m.geom(w.tyre_geoms[int(ty.wheel_index[k])]).name
            out.append(
                f"{name}: sigma_max = p_Ky1 N_ref / C_Fy = {1000 * sigma_max:.1f} mm is not below the trail "
                f"{1000 * e:.1f} mm (shimmy): lower tyre_cornering_stiffness_factor or raise the slide's stiffness"
            )
    return out


def hitch_stop_problems(m: mujoco.MjModel, ids: Ids) -> list[str]:
    """``hitch_yaw``: axis z, a symmetric range (the stop) within HITCH_LIMIT_RANGE_RAD; at either stop the
    trailer's collision geoms clear the vehicle's (so the stop, not a body contact, ends a fold)."""
    j = m.joint(tn.HITCH_YAW_JOINT)
    lo, hi = (float(v) for v in m.jnt_range[j.id])
    out = []
    if not np.allclose(m.jnt_axis[j.id], [0, 0, 1]):
        out.append("joint hitch_yaw: axis must be z")
    if not int(m.jnt_limited[j.id]) or abs(lo + hi) > 1e-9:
        out.append(f"joint hitch_yaw: range {lo:g} {hi:g} must be symmetric (-a a): the mechanical stop")
    a_lo, a_hi = HITCH_LIMIT_RANGE_RAD
    limit = min(-lo, hi)
    if not a_lo <= limit <= a_hi:
        out.append(f"joint hitch_yaw: stop {limit:g} rad outside {a_lo:g} .. {a_hi:.3g} rad")
        return out
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for sign in (-1.0, 1.0):
        d.qpos[ids.hitch_yaw_qpos] = sign * limit
        mujoco.mj_kinematics(m, d)
        gap = min(
            (
                mujoco.mj_geomDistance(m, d, g1, g2, 1.0, None)
                for g1 in ids.trailer_collision_geoms
                for g2 in ids.vehicle_collision_geoms
            ),
            default=1.0,
        )
        if gap <= 0.0:
            out.append(
                f"at the hitch stop {sign * limit:+.2f} rad the trailer touches the vehicle ({1000 * gap:.0f} mm): "
                "narrow hitch_yaw's range or lengthen the tow bar"
            )
    return out


RULES = {
    "footprint": footprint_problems,
    "axle": axle_problems,
    "castors": castor_problems,
    "shimmy": shimmy_problems,
    "hitch stop": hitch_stop_problems,
}


def _xy(pos: np.ndarray) -> str:
    return f"({pos[0]:g}, {pos[1]:g})"
