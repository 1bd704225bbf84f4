"""Static support loads by the lever rule, to check the twin's contact loads against (tests, docs/twin.md).

The tow bar is pinned at both ends (hitch: yaw + pitch; trailer clevis: pitch + roll), so at rest it is a
beam on two pins: the hitch carries the bar's weight times (1 - x_cg / L) and the trailer carries the rest
at the clevis. The trailer itself (body, castors, wheels, payload, plus that share of the bar) stands on
its n >= 3 supports. For n = 3 the lever rule is exact; for the four wheels or feet of every trailer here
the split is statically indeterminate, and the rule used is the one of equal, linear support
stiffnesses: loads ``N_i = a + b x_i + c y_i`` (a plane over the support points) fitted to the total weight
and its two moments, i.e. the minimum-norm solution of the three equilibrium equations. With the payload
on the centre line this reduces to the two-axle lever rule, whatever the stiffnesses.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin import names as tn
from twin.castors import contact_normal_forces_n


def plane_lever_rule_n(support_xy: np.ndarray, weight_n: float, cog_xy: np.ndarray) -> np.ndarray:
    """Loads (N) on supports at ``support_xy`` (n x 2) carrying ``weight_n`` whose centre of gravity is
    ``cog_xy``: the equal-stiffness (minimum-norm) solution of sum N = W and its two moment equations."""
    pts = np.asarray(support_xy, float)
    A = np.vstack([np.ones(len(pts)), pts[:, 0], pts[:, 1]])  # 3 x n
    b = weight_n * np.array([1.0, cog_xy[0], cog_xy[1]])
    return A.T @ np.linalg.solve(A @ A.T, b)


def stiffness_rule_loads_n(
    support_xy: np.ndarray, stiffness_n_m: np.ndarray, weight_n: float, cog_xy: np.ndarray
) -> np.ndarray:
    """Loads (N) of a rigid body on vertical linear springs (stiffness ``stiffness_n_m`` at ``support_xy``)
    carrying ``weight_n`` at ``cog_xy``: the springs' compression is a plane w = a + b x + c y, N_i = K_i w_i,
    fitted to the three equilibrium equations; a spring that would pull lifts off (N = 0) and the rest are
    solved again (unilateral supports)."""
    pts = np.asarray(support_xy, float)
    k = np.asarray(stiffness_n_m, float)
    b = weight_n * np.array([1.0, cog_xy[0], cog_xy[1]])
    active = np.ones(len(pts), dtype=bool)
    while True:
        A = np.vstack([np.ones(len(pts)), pts[:, 0], pts[:, 1]])  # 3 x n
        Ka = np.where(active, k, 0.0)
        plane = np.linalg.lstsq((A * Ka) @ A.T, b, rcond=None)[0]
        w = A.T @ plane
        loads = Ka * w
        if np.all(w[active] >= 0.0) or active.sum() <= 3:
            return loads
        active[np.flatnonzero(active)[np.argmin(w[active])]] = False


def support_points_xy(m: mujoco.MjModel, d: mujoco.MjData, support_geoms: tuple[int, ...]) -> np.ndarray:
    """Each support's contact point (mean over its contacts), or its geom centre where it does not touch."""
    pts = np.array([d.geom_xpos[g, :2] for g in support_geoms], dtype=float)
    acc, count = _contact_sums(d, support_geoms)
    touching = count > 0
    pts[touching] = acc[touching] / count[touching, None]
    return pts


def _contact_sums(d: mujoco.MjData, support_geoms: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Per support: the sum of its contacts' xy points and how many contacts it has."""
    acc = np.zeros((len(support_geoms), 2))
    count = np.zeros(len(support_geoms))
    index = {gid: k for k, gid in enumerate(support_geoms)}
    for i in range(d.ncon):
        c = d.contact[i]
        k = index.get(int(c.geom2), index.get(int(c.geom1), -1))
        if k >= 0:
            acc[k] += c.pos[:2]
            count[k] += 1
    return acc, count


def trailer_weight_and_cog(
    m: mujoco.MjModel, d: mujoco.MjData, tow_bar_body: int, trailer_body: int, gravity_m_s2: float | None = None
) -> tuple[float, np.ndarray, float]:
    """(weight N the trailer's supports carry, its centre of gravity xy, the hitch's vertical load N): the
    trailer subtree plus the tow bar's clevis share (a uniform bar pinned at both ends)."""
    g = float(-m.opt.gravity[2]) if gravity_m_s2 is None else gravity_m_s2
    hitch = d.xpos[tow_bar_body, :2]
    clevis = d.xanchor[m.joint(tn.HITCH_PITCH_JOINT).id, :2]
    bar_w = float(m.body_mass[tow_bar_body]) * g
    bar_cg = d.xipos[tow_bar_body, :2]
    length = float(np.linalg.norm(clevis - hitch))
    frac_clevis = float(np.dot(bar_cg - hitch, clevis - hitch)) / length**2
    w_tr = float(m.body_subtreemass[trailer_body]) * g
    cog_tr = d.subtree_com[trailer_body, :2]
    w = w_tr + bar_w * frac_clevis
    cog = (w_tr * cog_tr + bar_w * frac_clevis * clevis) / w
    return w, cog, bar_w * (1.0 - frac_clevis)


def lever_rule_loads_n(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    support_geoms: tuple[int, ...],
    tow_bar_body: int,
    trailer_body: int,
    gravity_m_s2: float | None = None,
) -> tuple[np.ndarray, float]:
    """Lever-rule loads of the trailer's supports (at their contact points in ``d``) and the hitch's
    vertical load (N), for the rig at rest in ``d`` (kinematics computed)."""
    # contact points of the supports (one per support; mean if several)
    pts, count = _contact_sums(d, support_geoms)
    if np.any(count == 0):
        raise ValueError("a trailer support is not in contact: no lever rule")
    pts /= count[:, None]
    w, cog, hitch_n = trailer_weight_and_cog(m, d, tow_bar_body, trailer_body, gravity_m_s2)
    return plane_lever_rule_n(pts, w, cog), hitch_n


LOAD_TOLERANCE = 0.02  # each support's settled load within 2 % of its lever-rule load
HITCH_TOLERANCE = 0.05  # the hitch's load within 5 % of the bar share (and of half the bar's weight: a uniform bar)


def static_load_problems(m: mujoco.MjModel, d: mujoco.MjData, ids) -> list[str]:
    """What is wrong with the settled rig ``d`` (twin.castors.settle_at_rest) against the lever rule: every
    support's contact load within LOAD_TOLERANCE of its lever-rule load, supports and hitch carrying the whole
    weight, the hitch carrying the tow bar's share and (a uniform bar pinned at both ends) half its weight,
    nothing of the trailer's. ``ids``: the model's twin.compose.Ids. Empty: all hold."""
    g = float(-m.opt.gravity[2])
    sim = contact_normal_forces_n(m, d, ids.trailer_ground_geoms)
    try:
        expected, hitch_expected = lever_rule_loads_n(
            m, d, ids.trailer_ground_geoms, ids.tow_bar_body, ids.trailer_body
        )
    except ValueError as exc:
        return [str(exc)]
    out = []
    names = [m.geom(gid).name.removeprefix(tn.TRAILER) for gid in ids.trailer_ground_geoms]
    for name, s, e in zip(names, sim, expected, strict=True):
        if not abs(s - e) <= LOAD_TOLERANCE * e:
            out.append(f"{name}: {s:.1f} N at rest, the lever rule says {e:.1f} N")
    weight = float(m.body_subtreemass[ids.tow_bar_body]) * g
    hitch = float(d.cfrc_int[ids.tow_bar_body, 5])
    if abs(sim.sum() + hitch - weight) > 0.005 * weight:
        out.append(f"supports {sim.sum():.1f} N + hitch {hitch:.1f} N do not carry the weight {weight:.1f} N")
    half_bar = 0.5 * float(m.body_mass[ids.tow_bar_body]) * g
    off_share = abs(hitch - hitch_expected) > HITCH_TOLERANCE * hitch_expected
    if off_share or abs(hitch - half_bar) > HITCH_TOLERANCE * half_bar:
        out.append(
            f"hitch carries {hitch:.2f} N, the tow bar's share is {hitch_expected:.2f} N (half the bar "
            f"{half_bar:.2f} N): the trailer's weight must not hang on the bar"
        )
    return out
