"""twin.latency: the robot's error sources (command latency, servo lag, sensor latencies, LiDAR sweep)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twin import Twin, TwinConfig
from twin.config import BoxObstacle, NoiseConfig
from twin.errors import TwinConfigError
from twin.latency import ErrorSources, RobotErrors
from twin.state import IPSI, IX, IZETA

QUIET = NoiseConfig.zero()


def _drive(errors: ErrorSources, ticks: int, cmd, lidar: bool = False, obstacles=(), seed: int = 0):
    tw = Twin(
        TwinConfig(
            trailer="platform_trolley",
            payload_kg=10.0,
            lidar=lidar,
            noise=QUIET,
            errors=errors,
            obstacles=obstacles,
            seed=seed,
            random_castors=False,
        )
    )
    obs = [tw.reset()]
    for k in range(ticks):
        obs.append(tw.step(*cmd(k)))
    return tw, obs


def test_defaults_are_off_and_robot_values_documented():
    assert not TwinConfig().errors.enabled and not ErrorSources().enabled
    r = ErrorSources.robot()
    assert r.enabled and r.command_latency_s > 0 and r.lidar_sweep_s == pytest.approx(TwinConfig().control_dt_s)
    for g in ErrorSources.GROUPS:
        off = r.without(g)
        assert all(getattr(off, f) == 0.0 for f in ErrorSources.GROUPS[g])
        assert off.enabled
    with pytest.raises(TwinConfigError, match="unknown error-source group"):
        r.without("gremlins")


@pytest.mark.parametrize(
    "bad",
    [
        dict(command_latency_s=-0.01),
        dict(pose_latency_s=0.01, pose_jitter_s=0.02),
        dict(lidar_sweep_s=0.2),
        dict(imu_latency_s=math.nan),
        dict(odom_latency_s=1.0),
    ],
)
def test_bad_sources_are_one_clear_error(bad):
    with pytest.raises(TwinConfigError, match="errors"):
        TwinConfig(errors=ErrorSources(**bad))


def test_command_queue_and_servo_lag():
    """The low level sees the command sent command_latency / sub_dt sub-steps ago, its steering angle
    through a first-order lag of time constant steer_servo_tau_s."""
    e = RobotErrors(ErrorSources(command_latency_s=0.06, steer_servo_tau_s=0.0), 0.02, 5, 0)
    out = [e.setpoint(float(i), 0.1 * i) for i in range(8)]
    assert [o[0] for o in out] == [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]  # 3 sub-steps late
    e = RobotErrors(ErrorSources(steer_servo_tau_s=0.08), 0.02, 5, 0)  # no rate limit
    d = [e.setpoint(0.0, 0.3)[1] for _ in range(4)]
    a = 1.0 - math.exp(-0.02 / 0.08)
    np.testing.assert_allclose(d, [0.3 * (1 - (1 - a) ** (i + 1)) for i in range(4)], rtol=1e-12)
    e = RobotErrors(ErrorSources(steer_servo_tau_s=0.08), 0.02, 5, 0, max_steer_rate_rad_s=1.0)
    d = [e.setpoint(0.0, 0.3)[1] for _ in range(3)]  # the lag filters the rate-limited ramp 0.02, 0.04, ...
    np.testing.assert_allclose(d, [a * 0.02, a * 0.02 + a * (0.04 - a * 0.02), d[1] + a * (0.06 - d[1])], rtol=1e-12)


def test_command_latency_and_servo_lag_slow_the_response():
    """Step in speed and steering from rest: with the latency the rig has moved less after 0.3 s,
    and with the servo lag its steering angle rises later."""

    def cmd(k):
        return (0.6, 0.3)

    _, ideal = _drive(ErrorSources(), 3, cmd)
    _, late = _drive(ErrorSources(command_latency_s=0.06), 3, cmd)
    _, lag = _drive(ErrorSources(steer_servo_tau_s=0.08), 3, cmd)
    assert late[3].state_true[IX] < 0.8 * ideal[3].state_true[IX]  # accel ramp: x ~ (t - latency)^2
    assert lag[1].input_meas[1] < ideal[1].input_meas[1] - 0.02
    np.testing.assert_allclose(lag[1].state_true[IX], ideal[1].state_true[IX], atol=5e-3)  # speed unaffected


def test_pose_and_imu_latency_measure_the_past():
    """Noise-free sensors: at constant speed the measured x trails the true x by v * pose_latency;
    in a steady turn the measured trailer yaw trails by omega * imu_latency."""
    v = 0.6

    def straight(k):
        return (v, 0.0)

    _, obs = _drive(ErrorSources(pose_latency_s=0.05), 40, straight)
    lag_m = obs[-1].state_true[IX] - obs[-1].state[IX]
    assert lag_m == pytest.approx(v * 0.05, abs=2e-3)

    def turn(k):
        return (v, 0.3)

    _, obs = _drive(ErrorSources(imu_latency_s=0.03), 120, turn)
    omega = obs[-1].state_true[4]
    assert abs(omega) > 0.1
    lag_rad = obs[-1].state_true[IZETA] - obs[-1].state[IZETA]
    assert lag_rad == pytest.approx(omega * 0.03, rel=0.1)
    assert obs[-1].state[IPSI] == pytest.approx(obs[-1].state_true[IPSI], abs=1e-9)  # the pose is not delayed


def test_lidar_sweep_distorts_and_latency_stamps_the_scan():
    """Driving at a wall: each beam is measured from the pose at its capture time in the sweep, the
    scan is stamped and posed at the end of the sweep lidar_latency before delivery."""
    v = 0.6
    wall = (BoxObstacle(x=8.0, y=0.0, yaw=0.0, length=0.2, width=6.0),)

    def cmd(k):
        return (v, 0.0)

    _, ideal = _drive(ErrorSources(), 30, cmd, lidar=True, obstacles=wall)
    src = ErrorSources(lidar_latency_s=0.02, lidar_sweep_s=0.1)
    _, dist = _drive(src, 30, cmd, lidar=True, obstacles=wall)
    s0, s1 = ideal[-1].scan, dist[-1].scan
    assert s1.t_s == pytest.approx(dist[-1].t_s - 0.02, abs=1e-9) and s0.t_s == pytest.approx(ideal[-1].t_s)
    i = int(round((0.0 - s1.angle_min_rad) / s1.angle_increment_rad))  # the beam straight ahead
    face = 8.0 - 0.1
    assert s0.ranges[i] == pytest.approx(face - s0.lidar_pose[0], abs=5e-3)
    # captured (1 - (chunk middle) / n) * sweep before the stamp, from farther back
    n, chunks = len(s1.ranges), src.lidar_chunks
    bounds = np.linspace(0, n, chunks + 1).astype(int)
    c = int(np.searchsorted(bounds, i, side="right")) - 1
    ahead_s = src.lidar_sweep_s * (1.0 - 0.5 * (bounds[c] + bounds[c + 1]) / n)
    assert s1.ranges[i] == pytest.approx(face - s1.lidar_pose[0] + v * ahead_s, abs=5e-3)
    assert dist[-1].state_true[IX] == pytest.approx(ideal[-1].state_true[IX], abs=1e-9)  # physics unchanged


def test_deterministic_given_the_seed_and_jitter_varies():
    src = ErrorSources.robot()

    def cmd(k):
        return (0.5, 0.3 * math.sin(0.2 * k))

    a = _drive(src, 25, cmd, seed=3)[1]
    b = _drive(src, 25, cmd, seed=3)[1]
    c = _drive(src, 25, cmd, seed=4)[1]
    assert all(np.array_equal(x.state, y.state) for x, y in zip(a, b, strict=False))
    assert any(not np.array_equal(x.state, y.state) for x, y in zip(a, c, strict=False))
    # jitter on: the measured lag changes from tick to tick
    no_jit = dataclasses.replace(src, pose_jitter_s=0.0, imu_jitter_s=0.0)
    d = _drive(no_jit, 25, cmd, seed=3)[1]
    assert any(not np.array_equal(x.state, y.state) for x, y in zip(a, d, strict=False))


def test_latency_compensation_recovers_the_state_where_the_command_acts():
    """nav.compensation: with the pose and IMU latencies and the command latency of the twin, the
    shifted history is much closer to the true state at t_k + command latency than the raw one."""
    from nav.compensation import compensate_history

    src = ErrorSources(command_latency_s=0.06, pose_latency_s=0.05, imu_latency_s=0.03)
    tw = Twin(
        TwinConfig(
            trailer="platform_trolley", payload_kg=10.0, lidar=False, noise=QUIET, errors=src, random_castors=False
        )
    )
    tw.reset()
    p = tw.params
    cmds = [(0.6, 0.25 * math.sin(0.15 * k)) for k in range(80)]
    meas, truth_at_act = [], []
    for _k, u in enumerate(cmds):
        o = tw.step(*u)
        meas.append(o.state.copy())
        truth_at_act.append(tw._errors.at(o.t_s + 0.0, tuple(range(1, 6))))  # truth now
    meas, truth = np.array(meas), np.array(truth_at_act)
    u = np.array(cmds)
    raw_err, comp_err = [], []
    for k in range(40, 70):
        xh = meas[k - 3 : k + 1]
        uh = u[k - 3 : k]  # u_{k-3}..u_{k-1}: the commands sent after those observations
        comp = compensate_history(xh, uh, p.control_dt_s, p.wheelbase_m, 0.05, 0.03, 0.06)
        # where the rig is when u_k starts acting: the truth 0.06 s after the observation of tick k
        # (between the samples of ticks k and k+1, linearly)
        target = truth[k] + 0.6 * (truth[k + 1] - truth[k])
        raw_err.append(np.abs(xh[-1, [IX, 1, IPSI, IZETA]] - target[[0, 1, 2, 3]]))
        comp_err.append(np.abs(comp[-1, [IX, 1, IPSI, IZETA]] - target[[0, 1, 2, 3]]))
    raw_err, comp_err = np.mean(raw_err, axis=0), np.mean(comp_err, axis=0)
    assert np.all(comp_err < 0.3 * raw_err), (raw_err, comp_err)
    zero = compensate_history(meas[:4], u[:3], p.control_dt_s, p.wheelbase_m, 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(zero, meas[:4])


def test_servo_lag_compensation_shifts_to_where_the_steering_acts():
    """nav.compensation with steer_lag_s (the servo lag as a dead time on the steering): on a
    kinematic bicycle whose speed acts cmd_latency and whose steering acts cmd_latency + lag after it
    is sent, measured with a pose latency, each compensated frame is the state at t_j + cmd + lag
    (exact up to the integration); without the lag term it is the state cmd + lag - cmd earlier."""
    from nav.compensation import compensate_history

    dt, ell, cmd, lag, pose_lat = 0.1, 0.65, 0.06, 0.08, 0.05
    rng = np.random.default_rng(4)
    u = np.column_stack([0.5 + 0.2 * rng.random(40), 0.4 * rng.uniform(-1.0, 1.0, 40)])  # u_m sent at m dt
    h = 1e-4

    def state_at(t_s: float) -> np.ndarray:  # integrate the bicycle from rest at the origin, t = 0
        x = np.zeros(5)
        for i in range(int(round(t_s / h))):
            tau = (i + 0.5) * h
            mv, md = int(np.floor((tau - cmd) / dt)), int(np.floor((tau - cmd - lag) / dt))
            v = u[mv, 0] if mv >= 0 else 0.0
            d = u[md, 1] if md >= 0 else 0.0
            x[IX] += v * math.cos(x[IPSI]) * h
            x[1] += v * math.sin(x[IPSI]) * h
            x[IPSI] += v * math.tan(d) / ell * h
        return x

    j = 12
    meas = np.array([state_at(m * dt - pose_lat) for m in range(j - 3, j + 1)])  # frames j-3..j as measured
    comp = compensate_history(meas, u[j - 3 : j], dt, ell, pose_lat, 0.0, cmd, lag)
    target = state_at(j * dt + cmd + lag)
    np.testing.assert_allclose(comp[-1, [IX, 1, IPSI]], target[[IX, 1, IPSI]], atol=2e-3)
    no_lag = compensate_history(meas, u[j - 3 : j], dt, ell, pose_lat, 0.0, cmd)
    assert abs(no_lag[-1, IPSI] - target[IPSI]) > 5.0 * abs(comp[-1, IPSI] - target[IPSI])
    np.testing.assert_array_equal(no_lag, compensate_history(meas, u[j - 3 : j], dt, ell, pose_lat, 0.0, cmd, 0.0))
