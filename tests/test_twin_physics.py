"""Physics of the twin: Ackermann circle, rigid-axle nonholonomy, castor trail, sliding box, LiDAR."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twin import Twin, TwinConfig
from twin.config import CircleObstacle, NoiseConfig
from twin.state import IOMEGA, IPSI, IZETA


def quiet(**kw) -> TwinConfig:
    kw.setdefault("noise", NoiseConfig.zero())
    kw.setdefault("lidar", False)
    return TwinConfig(**kw)


def fit_circle_radius(xy: np.ndarray) -> float:
    A = np.c_[2 * xy, np.ones(len(xy))]
    c = np.linalg.lstsq(A, (xy**2).sum(1), rcond=None)[0]
    return math.sqrt(c[2] + c[0] ** 2 + c[1] ** 2)


def body_velocity(tw: Twin, body: int) -> np.ndarray:
    """World-frame linear velocity of a body's frame origin (mj_objectVelocity reports it at the CoM)."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(tw.model, tw.data, mujoco.mjtObj.mjOBJ_BODY, body, res, 0)
    d = tw.data
    return res[3:] + np.cross(res[:3], d.xpos[body] - d.xipos[body])


@pytest.mark.parametrize("delta", [0.3, 0.6458])
def test_vehicle_circle_radius_and_no_rear_slip(delta: float) -> None:
    tw = Twin(quiet(trailer="flight_case", friction=1.0))
    tw.reset()
    xy, slip = [], []
    for k in range(250):
        o = tw.step(0.3, delta)
        if k >= 120:  # past the steering ramp and the trailer transient
            xy.append(o.state_true[:2])
            R = tw.data.xmat[tw.ids.base_body].reshape(3, 3)
            slip.append(abs(R[:, 1] @ body_velocity(tw, tw.ids.base_body)))
    radius = fit_circle_radius(np.array(xy))
    expected = tw.params.wheelbase_m / math.tan(delta)
    assert abs(radius - expected) / expected < 0.05
    assert max(slip) < 0.02  # rear-axle lateral slip < 2 cm/s


def _rigid_axle(tw: Twin) -> tuple[int, int, float]:
    m = tw.model
    left, right = m.body("trailer/rigid_rl_wheel").id, m.body("trailer/rigid_rr_wheel").id
    # hitch -> rigid axle distance, read from the model (trailer body frame origin = hitch)
    axle_m = -0.5 * (m.body_pos[left][0] + m.body_pos[right][0])
    return left, right, float(axle_m)


def test_trolley_rigid_axle_is_nonholonomic_and_follows_one_trailer_model() -> None:
    tw = Twin(quiet(trailer="platform_trolley", payload_kg=10.0))
    tw.reset()
    left, right, axle_m = _rigid_axle(tw)
    p = tw.params
    lat, err, omegas = [], [], []
    rng = np.random.default_rng(4)
    delta = 0.0
    for k in range(300):
        if k % 20 == 0:
            delta = float(rng.uniform(-0.35, 0.35))
        o = tw.step(0.5, delta)
        x = o.state_true
        zeta = tw.data.xmat[tw.ids.trailer_body].reshape(3, 3)
        e_lat = zeta[:, 1]
        v_axle = 0.5 * (body_velocity(tw, left) + body_velocity(tw, right))
        lat.append(abs(e_lat @ v_axle))
        # one-trailer kinematics: omega_zeta = (v sin(theta) - l_fh omega_psi cos(theta)) / L
        R = tw.data.xmat[tw.ids.base_body].reshape(3, 3)
        v = R[:, 0] @ body_velocity(tw, tw.ids.base_body)
        omega_psi = tw.data.cvel[tw.ids.base_body, 2]
        theta = x[IPSI] - x[IZETA]
        model = (v * math.sin(theta) - p.l_fh_m * omega_psi * math.cos(theta)) / axle_m
        err.append(x[IOMEGA] - model)
        omegas.append(x[IOMEGA])
    assert max(lat[20:]) < 0.01  # rigid axle: lateral velocity < 1 cm/s
    rms = float(np.sqrt(np.mean(np.square(err[20:]))))
    assert rms < 0.01  # rad/s (stated tolerance)
    assert np.std(omegas) > 0.05  # ...against a yaw-rate signal several times larger


def _castor_misalignment_deg(tw: Twin) -> list[float]:
    """Angle between (pivot -> wheel centre) and minus the pivot's velocity; 0 = trailing perfectly."""
    m, d = tw.model, tw.data
    out = []
    for b in range(m.nbody):
        name = m.body(b).name
        if name.startswith("trailer/castor_") and not name.endswith(("_wheel", "_tread")):
            w = m.body(name + "_wheel").id
            v = body_velocity(tw, b)[:2]
            off = (d.xpos[w] - d.xpos[b])[:2]
            c = -(off @ v) / (np.linalg.norm(off) * np.linalg.norm(v) + 1e-12)
            out.append(math.degrees(math.acos(float(np.clip(c, -1.0, 1.0)))))
    return out


@pytest.mark.parametrize("trailer", ["platform_trolley", "flight_case", "suitcase"])
def test_castors_swivel_to_trail_behind_their_pivot(trailer: str) -> None:
    tw = Twin(quiet(trailer=trailer, seed=1))  # seeded random parked castor angles
    tw.reset()
    assert max(abs(tw.data.qpos[q]) for q in tw.ids.swivel_qpos) > 1.0  # some castor starts far off
    for _ in range(10):  # 1 s at 0.5 m/s from rest
        tw.step(0.5, 0.0)
    assert max(_castor_misalignment_deg(tw)) < 15.0
    for _ in range(20):
        tw.step(0.5, 0.0)
    # direction change: reverse. The speed ramp (max_accel_m_s2, 0.5 m/s^2) passes v = 0 after 1 s and
    # reaches -0.5 m/s after 2 s; the castors must have flipped round 1 s later (about 1 s at 0.5 m/s).
    ramp_s = 1.0 / float(tw.model.numeric("hunter/max_accel_m_s2").data[0])
    for _ in range(round((ramp_s + 1.0) / tw.cfg.control_dt_s)):
        tw.step(-0.5, 0.05)
    assert tw.data.qvel[tw.ids.root_dof] < -0.4
    assert max(_castor_misalignment_deg(tw)) < 15.0


def _yaw_rate_response(trailer: str) -> np.ndarray:
    tw = Twin(quiet(trailer=trailer, payload_kg=10.0))
    tw.reset()
    out = []
    for k in range(120):
        o = tw.step(0.5, 0.4 if 20 <= k < 60 else -0.2)
        out.append(o.state_true[IOMEGA])
    return np.array(out)


def test_flight_case_yaw_response_differs_from_trolley() -> None:
    trolley = _yaw_rate_response("platform_trolley")
    case = _yaw_rate_response("flight_case")
    diff = float(np.sqrt(np.mean((trolley - case) ** 2)))
    assert diff > 0.05  # rad/s RMS over 12 s under identical inputs


def _mean_drive_effort(payload_kg: float) -> tuple[float, float]:
    tw = Twin(quiet(trailer="storage_box", payload_kg=payload_kg))
    tw.reset()
    x0 = tw.data.xpos[tw.ids.trailer_body].copy()
    efforts = []
    for k in range(60):
        tw.step(0.5, 0.0)
        if k >= 30:
            efforts.append(tw.drive_effort_nm())
    moved = float(np.linalg.norm(tw.data.xpos[tw.ids.trailer_body] - x0))
    return float(np.mean(efforts)), moved


def test_storage_box_slides_and_payload_adds_drag() -> None:
    light, moved = _mean_drive_effort(0.0)
    heavy, _ = _mean_drive_effort(20.0)
    assert moved > 2.5  # the wheel-less box was dragged 6 s x 0.5 m/s
    # Coulomb drag grows by mu_skid * 20 kg * g; at the wheel: times the wheel radius
    assert heavy - light > 0.5 * 0.8 * 0.45 * 20.0 * 9.81 * 0.13


def test_hitch_limit_holds_and_forced_jackknife_is_self_collision() -> None:
    tw = Twin(quiet(trailer="platform_trolley"))
    tw.reset()
    lim = tw.params.hitch_limit_rad
    seen_self = False
    worst = 0.0
    for _k in range(150):  # reversing with full lock jackknifes a trolley
        tw.step(-0.6, 0.6458)
        worst = max(worst, abs(tw.hitch_angle_true()))
        seen_self |= tw.collision_report().self_collision
    assert worst <= lim + 0.05
    assert worst > lim - 0.1
    assert seen_self


def test_lidar_sees_known_obstacle_at_right_range() -> None:
    obst = CircleObstacle(x=5.0, y=0.0, r=0.4)
    tw = Twin(quiet(trailer="suitcase", obstacles=(obst,), lidar=True))
    o = tw.reset()
    scan = o.scan
    assert scan is not None and len(scan.ranges) >= 360
    lx, ly, lyaw = scan.lidar_pose
    i0 = int(round((0.0 - scan.angle_min_rad) / scan.angle_increment_rad)) % len(scan.ranges)
    expected = math.hypot(obst.x - lx, obst.y - ly) - obst.r
    assert abs(scan.ranges[i0] - expected) < 0.02
    # own trailer (tall suitcase behind the vehicle) is not seen: rear beams see nothing
    rear = int(round((math.pi - 1e-9 - scan.angle_min_rad) / scan.angle_increment_rad)) % len(scan.ranges)
    assert np.isinf(scan.ranges[rear]) and np.isinf(scan.ranges[0])
    assert np.isfinite(scan.ranges).sum() < len(scan.ranges) // 4
    rep = tw.collision_report()
    assert (
        not rep.collision
        and abs(
            rep.min_clearance_m - (obst.x - obst.r - tw.params.vehicle_length_m + tw.params.vehicle_rear_overhang_m)
        )
        < 0.02
    )


def test_collision_with_obstacle_is_reported() -> None:
    tw = Twin(quiet(trailer="flight_case", obstacles=(CircleObstacle(x=2.0, y=0.0, r=0.3),)))
    tw.reset()
    hit = False
    for _ in range(40):
        tw.step(0.8, 0.0)
        rep = tw.collision_report()
        hit |= rep.collision
    assert hit and rep.min_clearance_m < 0.01


def test_lidar_beam_preselection_equals_full_multiray_scan() -> None:
    """The LiDAR casts only beams that can reach an obstacle; that must equal casting all 360."""
    from twin.config import BoxObstacle

    obst = (
        CircleObstacle(3, 0.5, 0.3),
        BoxObstacle(-2, 2, 0.5, 3, 0.4),
        CircleObstacle(0, -3, 1.0),
        BoxObstacle(6, -1, 1.2, 0.5, 0.5),
    )
    tw = Twin(quiet(trailer="suitcase", terrain="bumpy", obstacles=obst, lidar=True))
    tw.reset()
    lid = tw._lidar
    n = lid.n
    for k in range(40):
        tw.step(0.8, 0.5 * math.sin(k / 7))
        m, d = tw.model, tw.data
        R = d.site_xmat[lid.site].reshape(3, 3)
        gid, dist = np.zeros(n, np.int32), np.zeros(n)
        mujoco.mj_multiRay(
            m,
            d,
            d.site_xpos[lid.site],
            (lid.local_dirs @ R.T).ravel(),
            lid.geomgroup,
            1,
            -1,
            gid,
            dist,
            None,
            n,
            lid.range_max_m,
        )
        full = np.where((gid < 0) | (dist < lid.range_min_m), np.inf, dist)
        fast, _ = lid.scan(d)
        assert np.array_equal(full, fast)


@pytest.mark.parametrize("payload_kg", [0.0, 20.0])
def test_flight_case_comes_to_rest_when_the_tow_stops(payload_kg: float) -> None:
    """Coulomb swivel and rolling friction (twin.castors): once the vehicle has stopped after a turn,
    the case's yaw rate is below 0.05 rad/s within 0.5 s and stays there (viscous-only castors kept
    it rotating at 0.3-0.5 rad/s for > 1.5 s)."""
    tw = Twin(quiet(trailer="flight_case", payload_kg=payload_kg))
    tw.reset()
    for _ in range(40):  # 4 s turning left at 0.6 m/s
        o = tw.step(0.6, 0.4)
    assert o.state_true[IOMEGA] > 0.2  # the case was yawing with the vehicle
    rates, speeds = [], []
    for _ in range(30):
        o = tw.step(0.0, 0.4)
        rates.append(abs(o.state_true[IOMEGA]))
        speeds.append(abs(o.input_meas[0]))
    # vehicle at rest from k_stop on (1 m/s^2 ramp: ~0.6 s; the wheel-speed loop settles within 5 cm/s)
    k_stop = next(k for k in range(len(speeds)) if max(speeds[k:]) < 0.05)
    assert k_stop <= 10
    assert max(rates[k_stop + 5 :]) < 0.05  # 0.5 s after the vehicle stopped, and for 2 s after


@pytest.mark.parametrize("payload_kg", [0.0, 20.0])
def test_flight_case_settles_inside_the_hitch_limit_in_a_gentle_turn(payload_kg: float) -> None:
    """v = 0.6 m/s, delta = 0.25 (radius ~2 m, lateral acceleration ~0.17 m/s^2): the case trails
    inside the turn at a steady hitch angle well inside the 74.5 deg stop."""
    tw = Twin(quiet(trailer="flight_case", payload_kg=payload_kg))
    tw.reset()
    theta = []
    for _ in range(200):
        tw.step(0.6, 0.25)
        theta.append(tw.hitch_angle_true())
    last = np.array(theta[-50:])  # last 5 s
    lim = tw.params.hitch_limit_rad
    # measured 42-44 deg (0 / 20 kg): the swivels' dry friction holds the castors near the turn-entry
    # angle, above the 24 deg of an axle at the castor centroid (Coulomb hysteresis, flight_case README)
    assert max(abs(t) for t in theta) < 0.7 * lim
    assert np.all(last > 0.0)  # trails on the inside of a left turn, not swung out
    assert float(np.ptp(last)) < math.radians(3.0)  # settled: < 3 deg peak to peak


def test_castor_friction_is_load_proportional_and_follows_set_payload() -> None:
    """twin.castors: swivel torque = mu_b r_b N and rolling loss = C_rr r N from the static wheel loads;
    set_payload recomputes them exactly as a fresh model with that payload would."""
    light = Twin(quiet(trailer="flight_case", payload_kg=0.0))
    heavy = Twin(quiet(trailer="flight_case", payload_kg=20.0))
    w = light.ids.trailer_wheels
    swivels = [s for s in w.swivel_dofs if s >= 0]
    assert len(swivels) == 4 and len(w.spin_dofs) == 4
    fl_light, fl_heavy = light.model.dof_frictionloss, heavy.model.dof_frictionloss
    g = 9.81
    # the four castors carry the case's weight less what the hitch takes: 20 kg adds ~20 kg g in total
    arm = float(light.model.numeric("trailer/swivel_friction_arm_m").data[0])
    added_n = (fl_heavy[swivels].sum() - fl_light[swivels].sum()) / arm
    assert 0.7 * 20 * g < added_n < 1.1 * 20 * g
    assert np.all(fl_heavy[list(w.spin_dofs)] > 1.5 * fl_light[list(w.spin_dofs)])
    assert fl_light[swivels].min() > 0.01 and fl_heavy[swivels].max() < 0.2  # N m: real case castors
    light.set_payload(20.0)
    assert np.array_equal(light.model.dof_frictionloss, heavy.model.dof_frictionloss)
    light.reset(), heavy.reset()
    for _ in range(20):
        a, b = light.step(0.5, 0.3), heavy.step(0.5, 0.3)
    assert np.array_equal(a.state_true, b.state_true)


def test_lidar_reports_too_near_as_minus_inf_and_nothing_as_plus_inf() -> None:
    """REP 117 from the ray cast itself: a post nearer than range_min reads -inf (too close to
    measure, never free space), beams that hit nothing read +inf, the rest their distance."""
    import mujoco

    from twin import names as tn
    from twin.lidar import Lidar

    xml = f"""<mujoco><worldbody>
      <site name="lidar" pos="0 0 0.5"/>
      <geom type="cylinder" size="0.05 0.5" pos="0.2 0 0.5" group="{tn.GROUP_OBSTACLE}"/>
      <geom type="cylinder" size="0.05 0.5" pos="0 2.05 0.5" group="{tn.GROUP_OBSTACLE}"/>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    lidar = Lidar(m, 0, 360, range_min_m=0.3, range_max_m=12.0)
    r, _ = lidar.scan(d)
    ahead = int(round((0.0 - lidar.angle_min_rad) / lidar.angle_increment_rad))
    left = int(round((math.pi / 2 - lidar.angle_min_rad) / lidar.angle_increment_rad))
    behind = 0  # -pi
    assert r[ahead] == -np.inf  # the post 0.15 m away, inside range_min
    assert abs(r[left] - 2.0) < 1e-6
    assert r[behind] == np.inf
