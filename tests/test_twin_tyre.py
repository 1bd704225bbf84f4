"""Castor tyres (twin.tyre): relaxation length over distance, castor realignment against the model, no shimmy,
load-sensitive friction. docs/twin.md "Castor tyres"."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twin import Twin, TwinConfig
from twin.config import PHYSICS_DT_S, NoiseConfig
from twin.tyre import CastorTyres, shimmy_margin_m

CASTOR_TRAILERS = ("platform_trolley", "flight_case", "suitcase", "luggage_cart")


def _twin(trailer: str, payload_kg: float, **kw) -> Twin:
    return Twin(TwinConfig(trailer=trailer, payload_kg=payload_kg, noise=NoiseConfig.zero(), lidar=False, **kw))


def _tyres(tw: Twin) -> tuple[CastorTyres, np.ndarray]:
    """The castor tyres and their static loads (N)."""
    wl = tw._wheel_loads
    return wl.tyres, wl.static[wl.tyres.wheel_index]


def _point_velocity(m: mujoco.MjModel, d: mujoco.MjData, body: int, p: np.ndarray) -> np.ndarray:
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, res, 0)  # [omega, v at the com], world
    return res[3:] + np.cross(res[:3], p - d.xipos[body])


@pytest.mark.parametrize("trailer", CASTOR_TRAILERS)
def test_every_castor_has_a_compliant_tyre_with_sigma_below_its_trail(trailer: str) -> None:
    """Each swivel castor carries the tread (lateral slide + tilt hinge + equality); Routh-Hurwitz (twin.tyre):
    no shimmy at any speed while e > sigma, and sigma <= p_Ky1 N_ref / C_Fy at every load."""
    tw = _twin(trailer, 60.0)
    ty, loads = _tyres(tw)
    swivels = [s for s in tw.ids.trailer_wheels.swivel_dofs if s >= 0]
    assert len(ty.tilt_eq) == len(swivels) >= 2
    sigma = ty.relaxation_length_m(loads)
    assert np.all(sigma > 0.001) and np.all(shimmy_margin_m(ty, loads) > 0.0), (sigma, ty.trail_m)
    sigma_max = ty.law.p_ky1 * ty.law.ref_load_n / ty.lateral_stiffness_n_m
    assert np.all(sigma_max < ty.trail_m), (sigma_max, ty.trail_m)
    assert np.all(np.diff(ty.cornering_stiffness_n_rad(np.array([50.0, 100.0, 200.0]))) > 0)  # C_Fa grows with N


def _slip_angle_step(v_m_s: float) -> dict[str, float]:
    """Trolley, 20 kg, rolling straight at v; then both castor swivels are turned by 1.5 deg and held (joint limits
    pinned at the new angle): a step in the slip angle of the wheel plane. Sampled every physics step."""
    dt = PHYSICS_DT_S
    tw = _twin("platform_trolley", 20.0, random_castors=False, control_dt_s=dt, low_level_rate_hz=1.0 / dt)
    m, d = tw.model, tw.data
    tw.reset()
    ty, loads = _tyres(tw)
    lat = int(ty.lateral_dof[0])
    lat_q = int(m.jnt_qposadr[m.dof_jntid[lat]])
    tread = int(m.jnt_bodyid[m.dof_jntid[lat]])
    fork, wheel = int(m.body_parentid[tread]), tread + 1
    assert m.body_parentid[wheel] == tread
    for _ in range(round(2.0 / dt)):
        tw.step(v_m_s, 0.0)
    for j in range(m.njnt):
        if m.joint(j).name.startswith("trailer/swivel_"):
            q = m.jnt_qposadr[j]
            d.qpos[q] += math.radians(1.5)
            m.jnt_limited[j] = 1
            m.jnt_range[j] = (d.qpos[q] - 1e-5, d.qpos[q] + 1e-5)
            m.jnt_solref[j] = (2.0 * dt, 1.0)  # MuJoCo's stiffest limit
    mujoco.mj_forward(m, d)
    rows, s = [], 0.0
    for _ in range(round(0.12 / v_m_s / dt)):
        tw.step(v_m_s, 0.0)
        r_fork, r_tread = d.xmat[fork].reshape(3, 3), d.xmat[tread].reshape(3, 3)
        p0 = d.xpos[tread] - r_fork[:, 1] * d.qpos[lat_q]  # fork-fixed point at the undeflected wheel centre
        v_p = _point_velocity(m, d, fork, p0)
        v_x = abs(float(v_p @ r_fork[:, 0]))
        alpha = -float(v_p @ r_fork[:, 1]) / v_x  # slip angle of the wheel plane
        creep = float(_point_velocity(m, d, wheel, d.xpos[wheel]) @ r_tread[:, 1]) / v_x  # contact's own slip
        s += v_x * dt
        rows.append((s, float(d.qpos[lat_q]), alpha, creep, float(d.qvel[lat]) / v_x))
    r = np.array(rows)
    v1, alpha, creep, dv1_ds = r[:, 1], r[:, 2], r[:, 3], r[:, 4]
    # Pacejka eq. (7.3) on the contact's path: dv1/ds = (alpha + creep) - v1 / sigma, least squares in 1 / sigma
    y = alpha + creep - dv1_ds
    f = ty.lateral_stiffness_n_m[0] * v1
    i63 = int(np.argmax(np.abs(f) >= 0.632 * abs(f[-1])))
    return {
        "sigma_fit": float((v1 @ v1) / (v1 @ y)),
        "sigma": float(ty.relaxation_length_m(loads)[0]),
        # the largest slip angle of the first three physics steps: in the step of the swivels' jump the contact
        # holds the wheel (0.5 deg at 0.3 m/s with the elliptic cone), from the next step on the wheel plane's 1.3 deg
        "alpha0": float(np.max(np.abs(alpha[:3]))),
        "force_end": float(f[-1]),
        "s63": float(r[i63, 0]),
        "creep_end": float(creep[-1]),
    }


@pytest.mark.slow
def test_relaxation_length_is_over_distance_at_two_speeds() -> None:
    """After a step in slip angle the carcass force C_Fy v_1 builds up over the DISTANCE sigma = C_Fa(N) / C_Fy, at
    0.3 and 1.0 m/s alike (a time lag would take 3.3x the distance at the faster speed). Fitted sigma: 1.001 and
    1.006 x C_Fa / C_Fy at the 4 ms step with the elliptic cone (1.006 / 1.009 with the pyramidal one). MuJoCo's soft
    contact adds its own lateral creep in series (0.37 deg of contact slip at 0.3 m/s, 0.12 deg at 1.0 m/s; 0.52 /
    0.17 deg with the pyramidal cone), which the fit takes from the measured contact slip."""
    res = {v: _slip_angle_step(v) for v in (0.3, 1.0)}
    for v, r in res.items():
        assert r["alpha0"] > math.radians(1.0), (v, r)  # it was a step in slip angle
        assert abs(r["sigma_fit"] / r["sigma"] - 1.0) < 0.05, (v, r)
        assert r["force_end"] > 10.0, (v, r)  # the lateral force did build up
    assert res[1.0]["s63"] < 2.0 * res[0.3]["s63"], res  # over distance, not over time (3.3x)


def _castor_state(m: mujoco.MjModel, d: mujoco.MjData, fork: int, wheel: int) -> tuple[float, float, float]:
    """(signed angle from minus the pivot velocity to pivot -> wheel [0: trailing], pivot speed, velocity heading)."""
    v = _point_velocity(m, d, fork, d.xpos[fork])[:2]
    off = (d.xpos[wheel] - d.xpos[fork])[:2]
    ang = math.atan2(-v[0] * off[1] + v[1] * off[0], -(v[0] * off[0] + v[1] * off[1]))
    return ang, float(np.hypot(*v)), math.atan2(v[1], v[0])


def test_castor_realignment_after_a_reversal_matches_the_tyre_model() -> None:
    """Trolley, 20 kg: 3 s forward, then reverse at 0.5 m/s (steer 0.02). Each front castor turns from 160 to 10
    deg off trailing. Model prediction (twin.tyre): the castor angle phi (from minus the pivot velocity) obeys
    e dphi/ds = -sin(phi - alpha_t) - e dchi/ds along the pivot's MEASURED path (chi: heading of the pivot
    velocity; the reversing trolley yaws, which alone makes the straight-line law 3.47 e 19 % short), with the tyre
    slip angle alpha_t = (tau_s / e) / C_Fa(N) that carries the side force overcoming the swivel's dry friction
    tau_s (the contact's own creep, test above, in series with C_Fa would add 0.3 mm). The relaxation length itself
    adds < 1 mm here (the fork is light: the tyre's side force is a few N). Measured: 0.99 x the prediction; 1.19 x
    the straight-line law."""
    tw = _twin("platform_trolley", 20.0, random_castors=False, control_dt_s=0.02)
    m, d = tw.model, tw.data
    tw.reset()
    ty, loads = _tyres(tw)
    forks = [m.body(f"trailer/castor_{c}").id for c in ("fl", "fr")]
    wheels = [m.body(f"trailer/castor_{c}_wheel").id for c in ("fl", "fr")]
    for _ in range(150):
        tw.step(0.5, 0.0)
    rec = []
    for _ in range(300):
        tw.step(-0.5, 0.02)
        rec.append([_castor_state(m, d, f, w) for f, w in zip(forks, wheels, strict=True)])
    arr = np.array(rec)
    dt = tw.cfg.control_dt_s
    law = tw._wheel_loads.law
    tau_s = law.swivel_torque_nm(loads)
    c_fa = ty.cornering_stiffness_n_rad(loads)
    for i in range(2):
        e = float(ty.trail_m[i])
        alpha_t = float(tau_s[i] / e / c_fa[i])
        ang = np.abs(np.degrees(arr[:, i, 0]))
        s = np.cumsum(arr[:, i, 1] * dt)
        chi = np.unwrap(arr[:, i, 2])

        def crossing(th: float, start: int, ang: np.ndarray = ang, s: np.ndarray = s, i: int = i) -> tuple[int, float]:
            for j in range(max(start, 1), len(ang)):
                if ang[j] < th <= ang[j - 1]:
                    f = (ang[j - 1] - th) / (ang[j - 1] - ang[j])
                    return j, float(s[j - 1] + f * (s[j] - s[j - 1]))
            raise AssertionError(f"castor {i} never crossed {th} deg")

        j0, s0 = crossing(160.0, 1)
        _, s1 = crossing(10.0, j0)
        sign = math.copysign(1.0, float(arr[j0, i, 0]))
        phi, s_pred, frac0 = math.radians(160.0), None, (s[j0] - s0) / (s[j0] - s[j0 - 1])
        for j in range(j0, len(ang)):  # integrate the model along the measured path, 50 sub-steps per sample
            ds = (s[j] - s[j - 1]) * (frac0 if j == j0 else 1.0)
            dchi = sign * (chi[j] - chi[j - 1]) * (frac0 if j == j0 else 1.0)
            for q in range(50):
                phi += -math.sin(phi - alpha_t) / e * ds / 50 - dchi / 50
                if math.degrees(phi) < 10.0:
                    s_pred = s[j] - ds + ds * (q + 1) / 50 - s0
                    break
            if s_pred is not None:
                break
        assert s_pred is not None
        straight = e * math.log(math.tan(math.radians(80.0)) / math.tan(math.radians(10.0)))
        assert abs((s1 - s0) / s_pred - 1.0) < 0.10, (s1 - s0, s_pred, straight)
        assert ang[-50:].max() < 1.0  # trailing afterwards


@pytest.mark.parametrize("trailer", ["platform_trolley", "flight_case", "suitcase", "luggage_cart"])
def test_no_castor_shimmy_up_to_top_speed(trailer: str) -> None:
    """Theory (twin.tyre, von Schlippe / Routh-Hurwitz): e > sigma for every castor (previous test), so no shimmy at
    any speed. Sim: at the 1.5 m/s limit with 0 and 60 kg, the swivel rates stay below 0.05 rad/s once trailing, and
    a kick (every swivel 20 deg off, 3 rad/s) dies out within 2 s: no sustained oscillation."""
    for payload in (0.0, 60.0):
        tw = _twin(trailer, payload, seed=2)
        tw.reset()
        sw = [s for s in tw.ids.trailer_wheels.swivel_dofs if s >= 0]
        rates = []
        for k in range(100):
            if k == 70:  # kick: every swivel 20 deg off and spinning at 3 rad/s
                tw.data.qpos[list(tw.ids.swivel_qpos)] += math.radians(20.0)
                tw.data.qvel[sw] += 3.0
            tw.step(tw.params.max_speed_m_s, 0.0)
            if 60 <= k < 70 or k >= 90:
                rates.append(float(np.abs(tw.data.qvel[sw]).max()))
        assert tw.health_report().body_speed_m_s > 1.4
        assert max(rates) < 0.05, (payload, rates)


def test_tyre_friction_is_load_sensitive() -> None:
    """mu(N) = mu_floor (1 + p (N / N_ref - 1)), Pacejka's p_Dy2 form (twin.castors): the more loaded tyre grips
    relatively less; the contact pairs carry it, from the loads of the last control step."""
    tw = _twin("platform_trolley", 60.0, payload_position_m=(0.2, 0.0, 0.0))
    tw.reset()
    for _ in range(5):
        tw.step(0.0, 0.0)
    loads = tw.wheel_loads_n()
    law = tw._wheel_loads.law
    assert law.mu_sensitivity < 0
    pairs = tw.ids.ground_contact_pairs
    slots = tw.ids.trailer_tyre_slots
    mu = np.array([tw.model.pair_friction[pairs[s][0], 0] for s in slots])
    np.testing.assert_allclose(mu, tw.cfg.friction * tw._material_scale[list(slots)] * law.mu_factor(loads), rtol=1e-9)
    assert loads.max() > 1.2 * loads.min()  # the payload's position loads the tyres unevenly
    assert mu[np.argmax(loads)] < mu[np.argmin(loads)]
