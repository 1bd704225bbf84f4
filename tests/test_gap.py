"""Reality-gap mechanisms (twin.gap), each measured against physics in the composed twin.

References: a dead band's free play measured by turning the trailer slowly both ways against the held tow bar;
a toed rigid wheel's side force against the friction cone (a rigid axle with both wheels toed in must scrub, so
each tyre slides: |F_y| = mu N, pointing where the wheel is turned); a plate on the deck stays below mu g of
lateral deck acceleration and above it slips at (a - mu g) relative (Coulomb, kinetic = static); a castor's swivel
breakaway torque measured by a slow torque ramp; a free-rolling rig on a slope accelerates at
g sin(slope) M / M_eff (M_eff: the mass plus each wheel's spin inertia / r^2) less the rolling resistance.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from twin import Twin
from twin import gap as G
from twin import names as tn
from twin.compose import build_spec, compile_model
from twin.config import TwinConfig
from twin.errors import TwinConfigError


def _yaw(xmat: np.ndarray) -> float:
    return math.atan2(float(xmat[3]), float(xmat[0]))


# ----------------------------------------------------------------- profiles, sampling


def test_registry_and_overrides() -> None:
    assert set(G.REGISTRY) >= {"none", "typical", "worn"}
    assert G.load("none").is_none and not G.load("typical").is_none
    assert G.load("typical", floor_slope_rad=0.0).floor_slope_rad == 0.0
    assert TwinConfig().gap.is_none  # the default twin is the nominal MJCF
    with pytest.raises(TwinConfigError, match="unknown gap profile 'tipical'"):
        G.load("tipical")
    with pytest.raises(TwinConfigError, match="unknown gap field 'slope'"):
        G.load("typical", slope=0.1)
    with pytest.raises(TwinConfigError, match=r"gap.payload_friction = -0.1 is outside \[0, 2\]"):
        G.load("none", payload_friction=-0.1)
    assert G.from_value({"profile": "worn", "floor_slope_rad": 0.0}) == G.load("worn", floor_slope_rad=0.0)


def test_specimen_is_deterministic_in_the_seed_and_differs_across_seeds() -> None:
    spec = build_spec(TwinConfig(trailer="flight_case", lidar=False))
    gap = G.load("worn")
    a, b, c = G.sample(gap, spec, 1), G.sample(gap, spec, 1), G.sample(gap, spec, 2)
    assert a == b
    assert a.swivel_friction_scale != c.swivel_friction_scale and a.gravity != c.gravity
    assert len(set(a.swivel_friction_scale.values())) == 4  # every castor its own
    assert G.sample(dataclasses.replace(gap, specimen_seed=7), spec, 1) == G.sample(gap, spec, 7)
    # the compiled twins: same seed, the same specimen; another seed, another one
    m1, _ = compile_model(TwinConfig(trailer="flight_case", lidar=False, gap=gap, seed=1))
    m1b, _ = compile_model(TwinConfig(trailer="flight_case", lidar=False, gap=gap, seed=1))
    m2, _ = compile_model(TwinConfig(trailer="flight_case", lidar=False, gap=gap, seed=2))
    assert np.array_equal(m1.geom_size, m1b.geom_size) and np.array_equal(m1.body_pos, m1b.body_pos)
    assert not np.array_equal(m1.geom_size, m2.geom_size)


# ----------------------------------------------------------------- mechanisms


def test_clevis_dead_band_measures_its_setting() -> None:
    """The trailer turned slowly both ways (a 1 N m sine about z, 2 s period) against the held tow bar: while the
    torque presses (within 0.1 s of each peak, second period) its yaw relative to the bar rests at +b and -b, so
    the measured free play is 2 b (1 %: the stop's softness); past the take-up it never swings more than 10 % further
    (the impact on the stop)."""
    b = 0.02
    m, ids = compile_model(
        TwinConfig(trailer="platform_trolley", lidar=False, gap=G.load("none", clevis_yaw_play_rad=b))
    )
    m.opt.gravity[:] = 0.0  # in the air, weightless: only the applied torque turns the trailer
    d = mujoco.MjData(m)
    d.qpos[ids.root_qpos + 2] += 1.0
    bar_pitch = m.joint(tn.BAR_PITCH_JOINT)
    hold_q = [ids.root_qpos + i for i in range(7)] + [ids.hitch_yaw_qpos, int(bar_pitch.qposadr[0])]
    hold_v = [ids.root_dof + i for i in range(6)] + [ids.hitch_yaw_dof, int(bar_pitch.dofadr[0])]
    q0 = d.qpos[hold_q].copy()
    ts, rel = [], []
    period = 2.0
    for _ in range(round(2 * period / m.opt.timestep)):
        d.xfrc_applied[ids.trailer_body, 5] = 1.0 * math.sin(2 * math.pi * d.time / period)
        mujoco.mj_step(m, d)
        d.qpos[hold_q] = q0  # the vehicle and the bar held still
        d.qvel[hold_v] = 0.0
        mujoco.mj_kinematics(m, d)
        ts.append(d.time)
        rel.append(_yaw(d.xmat[ids.trailer_body]) - _yaw(d.xmat[ids.tow_bar_body]))
    t, r = np.array(ts), np.array(rel)
    left = float(np.median(r[np.abs(t - 1.25 * period) < 0.1]))
    right = float(np.median(r[np.abs(t - 1.75 * period) < 0.1]))
    assert left == pytest.approx(b, rel=0.01) and right == pytest.approx(-b, rel=0.01)
    assert left - right == pytest.approx(2 * b, rel=0.01)
    assert r.max() < 1.1 * b and r.min() > -1.1 * b


def test_hitch_pin_clearance_measures_its_setting() -> None:
    """The trailer pushed and pulled slowly along the bar (a 5 N sine, 2 s period) with the vehicle held: while the
    force presses, the tow bar rests +c and -c from the hitch (free travel 2 c within 2 %, each end 3 %)."""
    c = 0.001
    m, ids = compile_model(
        TwinConfig(trailer="platform_trolley", lidar=False, gap=G.load("none", hitch_pin_clearance_m=c))
    )
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[ids.root_qpos + 2] += 1.0
    hold_q = [ids.root_qpos + i for i in range(7)]
    hold_v = [ids.root_dof + i for i in range(6)]
    q0 = d.qpos[hold_q].copy()
    hitch = m.site(tn.HITCH_SITE).id
    ts, rel = [], []
    period = 2.0
    for _ in range(round(2 * period / m.opt.timestep)):
        d.xfrc_applied[ids.trailer_body, 0] = 5.0 * math.sin(2 * math.pi * d.time / period)
        mujoco.mj_step(m, d)
        d.qpos[hold_q] = q0
        d.qvel[hold_v] = 0.0
        mujoco.mj_kinematics(m, d)
        ts.append(d.time)
        rel.append(float(d.xpos[ids.tow_bar_body][0] - d.site_xpos[hitch][0]))
    t, r = np.array(ts), np.array(rel)
    pushed = float(np.median(r[np.abs(t - 1.25 * period) < 0.1]))  # force towards the vehicle (+x)
    pulled = float(np.median(r[np.abs(t - 1.75 * period) < 0.1]))
    assert pushed == pytest.approx(c, rel=0.03) and pulled == pytest.approx(-c, rel=0.03)
    assert pushed - pulled == pytest.approx(2 * c, rel=0.02)


def _rigid_tyre_forces(
    toe_in_rad: float, gap: G.GapConfig | None = None, start: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> list[tuple[float, float, float]]:
    """(lateral force in the trailer frame, normal load, contact friction) of the rear-left and rear-right rigid
    tyres, mean over 2-4 s of a straight tow at 0.5 m/s with 20 kg (``gap``: further mechanisms besides the toe)."""
    gap = dataclasses.replace(gap or G.GapConfig(), rigid_toe_in_rad=toe_in_rad)
    tw = Twin(
        TwinConfig(
            trailer="platform_trolley",
            payload_kg=20.0,
            lidar=False,
            random_castors=False,
            gap=gap,
            start=start,
        )
    )
    tw.reset()
    m, d = tw.model, tw.data
    tyres = [m.geom(tn.TRAILER + "rigid_rl_tyre").id, m.geom(tn.TRAILER + "rigid_rr_tyre").id]
    f = np.zeros(6)
    rows: dict[int, list[tuple[float, float, float]]] = {g: [] for g in tyres}
    for k in range(40):
        tw.step(0.5, 0.0)
        if k < 20:
            continue
        rot = d.xmat[tw.ids.trailer_body].reshape(3, 3)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            g = g1 if g1 in rows else g2 if g2 in rows else -1
            if g < 0:
                continue
            mujoco.mj_contactForce(m, d, i, f)
            fw = c.frame.reshape(3, 3).T @ f[:3]  # on geom2, world frame
            fb = rot.T @ (fw if g == g2 else -fw)  # on the tyre, trailer frame
            rows[g].append((float(fb[1]), float(fb[2]), float(c.friction[0])))
    return [tuple(np.mean(rows[g], axis=0)) for g in tyres]  # type: ignore[misc]


def test_toe_gives_the_friction_cone_side_force_by_its_direction() -> None:
    """Toe-in 0.01 rad on both rigid wheels: the axle cannot follow both headings, so each tyre scrubs sideways and
    carries mu N (its contact's load-sensitive friction) towards the side its front points to: inwards (left tyre -y,
    right +y). Toe-out flips both; left and right mirror each other. No toe: no side force."""
    (fl, nl, mul), (fr, nr, mur) = _rigid_tyre_forces(0.01)
    assert fl < 0 < fr
    assert abs(fl) == pytest.approx(mul * nl, rel=0.02)
    assert abs(fr) == pytest.approx(mur * nr, rel=0.02)
    assert fl == pytest.approx(-fr, rel=1e-6)
    (ol, _, _), (orr, _, _) = _rigid_tyre_forces(-0.01)
    assert ol == pytest.approx(-fl, rel=1e-3) and orr == pytest.approx(-fr, rel=1e-3)
    (zl, _, _), (zr, _, _) = _rigid_tyre_forces(0.0)
    assert abs(zl) < 1e-6 and abs(zr) < 1e-6


def test_grip_patch_scrubs_with_its_own_mu_n_at_any_heading() -> None:
    """A floor that is all patch (share 1, factor 0.5, no spread): the toed rigid tyres scrub with |F_y| = mu N
    where mu is the patch's (the contact's friction, 2 %), half the floor's (0.1 %: the load-sensitive factor moves
    with the load): |F_y| / N is 0.5 x that on the bare floor (1 %). The same with the rig started elsewhere and
    turned by 2 rad (the patch is the floor's, not the rig's), and with toe-out (the force flips)."""
    patch = G.load("none", grip_patch_fraction=1.0, grip_patch_factor=0.5)
    bare = _rigid_tyre_forces(0.01)
    for toe, start in ((0.01, (0.0, 0.0, 0.0)), (0.01, (3.0, -2.0, 2.0)), (-0.01, (-4.0, 5.0, -1.0))):
        on = _rigid_tyre_forces(toe, patch, start)
        for (f, n, mu), (f0, n0, mu0) in zip(on, bare, strict=True):
            assert abs(f) == pytest.approx(mu * n, rel=0.02)
            assert mu == pytest.approx(0.5 * mu0, rel=1e-3)  # x the load factor: the loads move by 1e-4
            assert (abs(f) / n) / (abs(f0) / n0) == pytest.approx(0.5, rel=0.01)
            assert math.copysign(1.0, f) == math.copysign(1.0, f0 * toe / 0.01)


def test_grip_patches_are_drawn_per_cell_and_written_where_each_tyre_stands() -> None:
    """Share 0.3, factor 0.7 +- 15 %: of 40 x 40 cells 30 % +- 3 % are patches, their factors average 0.7 (2 %) and
    spread 15 % (20 %); the draw is the seed's (the same for the same seed, another for another). Towed across the
    cells (0.6 m/s, 1 m cells), every ground contact's friction is the floor's x its cell's factor x the load
    factor it has off the patches (1e-9), and the run meets patches and bare floor both."""
    gap = G.load("none", grip_patch_fraction=0.3, grip_patch_factor=0.7, grip_patch_spread=0.15, grip_patch_size_m=1.0)
    a, b, c = G.grip_patches(gap, 1), G.grip_patches(gap, 1), G.grip_patches(gap, 2)
    assert a is not None and b is not None and c is not None and G.grip_patches(G.GapConfig(), 1) is None
    fa = np.array([[a.cell_factor(i, j) for j in range(-20, 20)] for i in range(-20, 20)])
    fb = np.array([[b.cell_factor(i, j) for j in range(-20, 20)] for i in range(-20, 20)])
    fc = np.array([[c.cell_factor(i, j) for j in range(-20, 20)] for i in range(-20, 20)])
    assert np.array_equal(fa, fb) and not np.array_equal(fa, fc) and a.origin_m != c.origin_m
    patches = fa[fa != 1.0]
    assert patches.size / fa.size == pytest.approx(0.3, abs=0.03)
    assert float(patches.mean()) == pytest.approx(0.7, rel=0.02)
    assert float(patches.std() / patches.mean()) == pytest.approx(0.15, rel=0.2)

    tw = Twin(TwinConfig(trailer="flight_case", payload_kg=10.0, lidar=False, gap=gap, seed=1))
    ref = Twin(TwinConfig(trailer="flight_case", payload_kg=10.0, lidar=False, seed=1))
    tw.reset()
    ref.reset()
    gc = list(tw.ids.ground_contact_geoms)
    steady = [k for k, g in enumerate(gc) if k not in set(tw.ids.trailer_tyre_slots)]  # no load factor on these
    mu0 = ref.model.geom_friction[gc, 0][steady]  # the bare floor's coefficient x each geom's material factor
    grip = G.grip_patches(gap, 1)
    assert grip is not None and len(steady) >= 4
    seen = set()
    for k in range(80):
        tw.step(0.6, 0.3 if k > 30 else 0.0)
        # written before each physics sub-step: the positions 20 ms on are 12 mm away; skip contacts near an edge
        xy = tw.data.geom_xpos[gc, :2][steady]
        f = np.array([grip.factor_at(x, y) for x, y in xy])
        near = [len({grip.cell_of(x + dx, y + dy) for dx in (-0.02, 0.02) for dy in (-0.02, 0.02)}) > 1 for x, y in xy]
        ok = ~np.array(near)
        assert np.allclose(tw.model.geom_friction[gc, 0][steady][ok], mu0[ok] * f[ok], rtol=1e-9, atol=0.0)
        seen |= set(np.round(f[ok], 6).tolist())
    assert 1.0 in seen and len(seen) > 2


def _plate_slip_m(mu: float, accel_m_s2: float, duration_s: float = 0.5) -> tuple[float, float]:
    """(the plate's slide on the deck, m, and its travel limit) after the deck is accelerated sideways (+y) for
    ``duration_s``. The rig is made 1e4 times heavier than the plate (the plate's pull does not slow the deck) and
    weightless after the payload friction mu m g was written; every rig body gets m_i a (a uniform push)."""
    cfg = TwinConfig(trailer="platform_trolley", payload_kg=20.0, lidar=False, gap=G.load("none", payload_friction=mu))
    m, ids = compile_model(cfg)
    m.opt.gravity[:] = 0.0
    rig = [b for b in range(1, m.nbody) if b != ids.plate_body]
    m.body_mass[rig] *= 1e4
    m.body_inertia[rig] *= 1e4
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    d.qpos[ids.root_qpos + 2] += 2.0
    d.xfrc_applied[rig, 1] = m.body_mass[rig] * accel_m_s2
    mujoco.mj_step(m, d, nstep=round(duration_s / m.opt.timestep))
    j = m.joint(G.PLATE_SLIDE_JOINTS[1])
    return float(d.qpos[j.qposadr[0]]), float(j.range[0])


def test_payload_slides_only_past_its_friction_limit() -> None:
    """mu 0.2, 20 kg: at 0.5 and 0.9 mu g the plate stays (< 0.2 mm), at 1.1 and 1.5 mu g it slips back by
    (a - mu g) t^2 / 2 within 2 %, at 2 mu g it stops at the deck's edge (half width minus the plate's radius)."""
    mu, g, t = 0.2, 9.81, 0.5
    for k in (0.5, 0.9):
        slip, _ = _plate_slip_m(mu, k * mu * g, t)
        assert abs(slip) < 2e-4
    for k in (1.1, 1.5):
        slip, _ = _plate_slip_m(mu, k * mu * g, t)
        assert slip == pytest.approx(-0.5 * (k - 1.0) * mu * g * t * t, rel=0.02)
    slip, edge = _plate_slip_m(mu, 2.0 * mu * g, t)
    assert edge == pytest.approx(-(0.30 - 0.15))  # trolley deck half width 0.30 m, plate radius 0.15 m
    assert slip == pytest.approx(edge, abs=2e-3)


def _swivel_breakaway_nm(gap: G.GapConfig) -> dict[str, float]:
    """Each castor's swivel breakaway torque: the rig weightless in the air (its friction was written from the
    static loads), a torque ramp of 0.2 N m/s on every swivel until it turns at 0.05 rad/s."""
    m, ids = compile_model(TwinConfig(trailer="flight_case", payload_kg=10.0, lidar=False, gap=gap))
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[ids.root_qpos + 2] += 2.0
    dofs = [s for s in ids.trailer_wheels.swivel_dofs if s >= 0]
    names = [m.joint(int(m.dof_jntid[s])).name for s in dofs]
    out: dict[str, float] = {}
    while d.time < 1.5 and len(out) < len(dofs):
        tau = 0.2 * d.time
        for s, n in zip(dofs, names, strict=True):
            d.qfrc_applied[s] = 0.0 if n in out else tau
        mujoco.mj_step(m, d)
        for s, n in zip(dofs, names, strict=True):
            if n not in out and d.qvel[s] > 0.05:
                out[n] = tau
    return out


def test_castor_spread_scales_each_swivel_breakaway_as_drawn() -> None:
    """30 % spread: every castor's measured breakaway torque is its drawn factor x the nominal one (3 %)."""
    gap = G.load("none", castor_swivel_friction_spread=0.3, specimen_seed=5)
    nominal, drawn = _swivel_breakaway_nm(G.GapConfig()), _swivel_breakaway_nm(gap)
    factors = G.sample(gap, build_spec(TwinConfig(trailer="flight_case", lidar=False)), 0).swivel_friction_scale
    assert len(nominal) == len(drawn) == 4
    assert max(factors.values()) - min(factors.values()) > 0.2  # the draw does spread them
    for name, f in factors.items():
        assert drawn[name] / nominal[name] == pytest.approx(f, rel=0.03)


def _free_roll_accel(slope_rad: float) -> tuple[float, float, float]:
    """(measured downhill acceleration, g sin(slope) M / M_eff, the deceleration of the trailer wheels' rolling
    resistance plus every wheel bearing's damping at the window's mean speed) of the empty
    trolley rig with the drive motors off (no brake), from 0.5 s to 1.5 s after release on the slope."""
    cfg = TwinConfig(
        trailer="platform_trolley", lidar=False, gap=G.load("none", floor_slope_rad=slope_rad, floor_downhill_rad=0.0)
    )
    m, ids = compile_model(cfg)
    for a in ids.drive_p_act + ids.drive_i_act:
        m.actuator_gainprm[a, :] = 0.0
        m.actuator_biasprm[a, :] = 0.0
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    d.qpos[ids.root_qpos + 2] = float(m.geom(tn.TYRE_GEOM).size[0]) + 0.0005
    ts, xs = [], []
    for _ in range(round(1.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        if d.time >= 0.5:
            ts.append(d.time)
            xs.append(float(d.qpos[ids.root_qpos]))
    accel = 2.0 * float(np.polyfit(ts, xs, 2)[0])
    mass = float(m.body_mass.sum())
    spin, rr, damping = 0.0, 0.0, 0.0
    for g in range(m.ngeom):
        if m.geom_group[g] != tn.GROUP_ROBOT_GROUND_CONTACT:
            continue
        b = int(m.geom_bodyid[g])
        hinges = [j for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]) if m.jnt_type[j] == 3]
        if not hinges:
            continue
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.body_iquat[b])
        r3, ax = rot.reshape(3, 3), m.jnt_axis[hinges[0]]
        dof = int(m.jnt_dofadr[hinges[0]])
        inertia = float(ax @ r3 @ np.diag(m.body_inertia[b]) @ r3.T @ ax) + float(m.dof_armature[dof])
        radius = float(m.geom_size[g, 0])
        spin += inertia / radius**2
        rr += float(m.dof_frictionloss[dof]) / radius  # the trailer wheels' rolling resistance (twin.castors)
        damping += float(m.dof_damping[dof]) / radius**2  # the wheel bearings' viscous drag, N per m/s
    m_eff = mass + spin
    v_mean = (xs[-1] - xs[0]) / (ts[-1] - ts[0])
    return accel, 9.81 * math.sin(slope_rad) * mass / m_eff, (rr + damping * v_mean) / m_eff


def test_a_free_rig_rolls_downhill_at_g_sin_slope_less_rolling_losses() -> None:
    """Slopes 0.02 and 0.04 rad: the difference of the accelerations is g (sin s2 - sin s1) M / M_eff within 8 %
    (the Coulomb losses cancel), and each loss (ideal - measured) is the trailer wheels' rolling resistance
    plus the wheel bearings' damping at the mean speed within 3 % (measured 0.5 / 0.8 % over). On the level it
    stays parked."""
    a1, ideal1, loss1 = _free_roll_accel(0.02)
    a2, ideal2, loss2 = _free_roll_accel(0.04)
    assert a2 - a1 == pytest.approx(ideal2 - ideal1, rel=0.08)
    for a, ideal, loss in ((a1, ideal1, loss1), (a2, ideal2, loss2)):
        assert 0.0 < a < ideal
        assert ideal - a == pytest.approx(loss, rel=0.03)
    a0, _, _ = _free_roll_accel(0.0)
    assert abs(a0) < 1e-3


def test_tyre_radius_spread_is_each_tyres_rolling_radius() -> None:
    """At rest each trailer wheel's centre stands at its drawn radius (f x the MJCF's) less its sinkage (its load
    over its stiffness) above the floor, within 0.05 mm: the floor sees the worn tyre."""
    from twin.castors import contact_normal_forces_n, settle_at_rest
    from twin.supports import tyre_vertical_stiffness

    gap = G.load("none", tyre_radius_spread=0.03, specimen_seed=3)
    m, ids = compile_model(TwinConfig(trailer="platform_trolley", payload_kg=20.0, lidar=False, gap=gap))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    loads = contact_normal_forces_n(m, d, ids.trailer_wheels.tyre_geoms)
    kb = tyre_vertical_stiffness(m)
    assert kb is not None
    m0, _ = compile_model(TwinConfig(trailer="platform_trolley", lidar=False))
    factors = G.sample(gap, build_spec(TwinConfig(trailer="platform_trolley", lidar=False)), 0).tyre_radius_scale
    assert max(abs(f - 1.0) for f in factors.values()) > 0.01
    for t, load in zip(ids.trailer_wheels.tyre_geoms, loads, strict=True):
        name = m.geom(t).name
        expect = float(m0.geom(name).size[0]) * factors[name] - load / kb[0]
        assert float(d.geom_xpos[t, 2]) == pytest.approx(expect, abs=5e-5)


def test_tyre_stiffness_spread_is_each_tyres_load_over_depth() -> None:
    """Load / contact depth at rest of each tyre is its MJCF stiffness x its drawn factor (1 %)."""
    from twin.castors import settle_at_rest
    from twin.supports import tyre_vertical_stiffness

    gap = G.load("none", tyre_stiffness_spread=0.2, specimen_seed=4)
    m, ids = compile_model(TwinConfig(trailer="platform_trolley", payload_kg=20.0, lidar=False, gap=gap))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    kb = tyre_vertical_stiffness(m)
    assert kb is not None
    factors = G.sample(gap, build_spec(TwinConfig(trailer="platform_trolley", lidar=False)), 0).tyre_stiffness_scale
    f = np.zeros(6)
    seen = {}
    for i in range(d.ncon):
        c = d.contact[i]
        for g in (int(c.geom1), int(c.geom2)):
            if g in ids.trailer_wheels.tyre_geoms:
                mujoco.mj_contactForce(m, d, i, f)
                seen[m.geom(g).name] = f[0] / -c.dist
    assert len(seen) == 4
    for name, k in seen.items():
        assert k == pytest.approx(kb[0] * factors[name], rel=0.01)


def test_scenario_twin_gap_reaches_the_twin(tmp_path) -> None:
    """[twin] gap = "worn" (or a table with a profile and overrides) gives the twin that profile; a bad name is one
    ScenarioError line naming the file."""
    from twin.scenario import ScenarioError, load_scenario

    base = 'name = "g"\ntrailer = "platform_trolley"\nstart = { x = 0.0, y = 0.0 }\ngoal = { x = 5.0, y = 0.0 }\n'
    p = tmp_path / "g.toml"
    p.write_text(base + '[twin]\ngap = "worn"\n')
    assert load_scenario(p).twin_config().gap == G.load("worn")
    p.write_text(base + '[twin.gap]\nprofile = "typical"\nfloor_slope_rad = 0.0\n')
    assert load_scenario(p).twin_config().gap == G.load("typical", floor_slope_rad=0.0)
    p.write_text(base)
    assert load_scenario(p).twin_config().gap.is_none
    p.write_text(base + '[twin]\ngap = "shiny"\n')
    with pytest.raises(ScenarioError, match="unknown gap profile 'shiny'") as e:
        load_scenario(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)
    p.write_text(base + '[twin]\ngapp = "worn"\n')
    with pytest.raises(ScenarioError, match="twin.gapp: unknown key"):
        load_scenario(p)


def test_set_payload_rewrites_the_slide_friction() -> None:
    """Twin.set_payload (datagen's payload sweep) gives the sliding plate mu x its new weight."""
    tw = Twin(TwinConfig(trailer="platform_trolley", payload_kg=5.0, lidar=False, gap=G.load("typical")))
    dof = int(tw.model.joint(G.PLATE_SLIDE_JOINTS[0]).dofadr[0])
    g_n = -float(tw.model.opt.gravity[2])
    assert tw.model.dof_frictionloss[dof] == pytest.approx(0.4 * 5.0 * g_n)
    tw.set_payload(20.0)
    assert tw.model.dof_frictionloss[dof] == pytest.approx(0.4 * 20.0 * g_n)


@pytest.mark.parametrize("trailer", ["platform_trolley", "storage_box"])
def test_gap_none_compiles_the_nominal_model(trailer: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """gap none: the compiled model is the one without the gap hook, array for array (and a short rollout's qpos
    the same bits). The comparison with the tree before twin.gap existed is in docs/twin.md "Reality gap"."""
    import twin.compose as C

    cfg = TwinConfig(trailer=trailer, payload_kg=10.0, lidar=False)
    m1, _ = compile_model(cfg)
    monkeypatch.setattr(C, "apply_to_spec", lambda spec, gap, seed: None)
    m0, _ = compile_model(cfg)
    for name in ("qpos0", "body_pos", "body_quat", "geom_size", "dof_frictionloss", "jnt_range", "pair_solref"):
        assert np.array_equal(getattr(m0, name), getattr(m1, name)), name
    assert np.array_equal(m0.opt.gravity, m1.opt.gravity) and m0.nnumeric == m1.nnumeric
    runs = []
    for m in (m0, m1):
        d = mujoco.MjData(m)
        d.ctrl[:] = 0.3
        mujoco.mj_step(m, d, nstep=200)
        runs.append(d.qpos.copy())
    assert np.array_equal(runs[0], runs[1])
