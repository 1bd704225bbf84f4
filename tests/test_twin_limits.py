"""The 4 ms physics step at the limits: the hitch stop, speeds above the commanded limit, paver edges.

References: the same run at a 0.5 ms step (without the twin's substeps at the limits), and the rolling condition
of a loaded wheel (rim speed = the ground speed of its centre along the wheel plane).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from twin import Twin, TwinConfig
from twin.config import NoiseConfig


def _cfg(**kw) -> TwinConfig:
    kw.setdefault("lidar", False)
    kw.setdefault("noise", NoiseConfig.zero())
    kw.setdefault("random_castors", False)
    return TwinConfig(**kw)


def _hard_turn(cfg: TwinConfig) -> tuple[np.ndarray, float]:
    """1 s straight, then full-speed-ish 0.8 m/s at delta 0.6 for 9 s: the trolley swings onto its hitch stop and
    is dragged round on it. Returns (x, y, psi, zeta) per control step and the largest |hitch angle|."""
    tw = Twin(cfg)
    tw.reset()
    out, worst = [], 0.0
    for i in range(100):
        st = tw.step(0.8, 0.0 if i < 10 else 0.6).state_true
        out.append(st[:4].copy())
        worst = max(worst, abs(tw.hitch_angle_true()))
    return np.array(out), worst


def test_a_run_on_the_hitch_stop_matches_a_half_millisecond_step() -> None:
    """60 kg trolley, friction 0.5, dragged round on its hitch stop for ~6 s: within 20 mm and 0.5 deg of the same
    run at a 0.5 ms step. Measured: 6.1 mm / 0.24 deg (1 ms substeps near the stop); 52 mm / 1.9 deg without them
    (the error grows while the stop is held, the rig sliding round at the grip limit), 24 mm / 0.7 deg at 2 ms."""
    base = _cfg(trailer="platform_trolley", payload_kg=60.0, friction=0.5)
    run, worst = _hard_turn(base)
    ref, _ = _hard_turn(dataclasses.replace(base, physics_dt_s=0.0005, limit_substeps=1))
    limit = Twin(base).params.hitch_limit_rad
    assert worst > limit - 0.02  # it was on the stop
    pos = float(np.max(np.hypot(*(run[:, :2] - ref[:, :2]).T)))
    ang = float(np.max(np.abs(run[:, 2:] - ref[:, 2:])))
    assert pos < 0.020 and ang < math.radians(0.5), (pos, math.degrees(ang))


def test_the_empty_trolley_settles_after_a_swivel_kick_above_the_speed_limit() -> None:
    """Towed at 2 m/s (the commanded limit raised for the test; 1.5 m/s is the robot's), every swivel kicked 20 deg:
    the swivel rates are below 0.05 rad/s and the swivels within 0.1 deg RMS from 1 s after the kick. Measured:
    0.004 deg RMS, < 0.001 rad/s (0.005 deg at 0.5 ms); without the substeps above 1.1 x the speed limit the 4 ms step
    goes unstable (9 deg RMS, 48 rad/s; from ~1.8 m/s)."""
    tw = Twin(_cfg(trailer="platform_trolley", seed=2))
    v = 2.0
    tw.params = dataclasses.replace(tw.params, max_speed_m_s=v)  # the command clip only
    for a in tw.ids.drive_p_act:
        tw.model.actuator_ctrlrange[a] = (-1.05 * v / tw.params.wheel_radius_m, 1.05 * v / tw.params.wheel_radius_m)
    tw.reset()
    swq = list(tw.ids.swivel_qpos)
    swd = [s for s in tw.ids.trailer_wheels.swivel_dofs if s >= 0]
    angles, rates = [], []
    for k in range(100):
        if k == 70:
            tw.data.qpos[swq] += math.radians(20.0)
        tw.step(v, 0.0)
        if k >= 80:
            angles.append(tw.data.qpos[swq].copy())
            rates.append(float(np.abs(tw.data.qvel[swd]).max()))
    assert tw.health_report().body_speed_m_s > 1.9
    a = np.degrees(np.array(angles))
    rms = float(np.sqrt(np.mean((a - a.mean(0)) ** 2)))
    assert max(rates) < 0.05 and rms < 0.1, (max(rates), rms)


def _spin_ups(trailer: str, seed: int, seconds: float = 60.0) -> tuple[int, int, float]:
    """Datagen's teleoperator, 60 kg, friction 0.5, bumpy pavers from the arena's centre; every 20 ms each loaded
    trailer wheel (> 1 N): |rim speed - ground speed of its centre along the wheel plane|. Returns (samples over
    1 m/s, samples, worst m/s)."""
    from datagen.config import DatagenConfig
    from datagen.excitation import ExcitationConfig, Teleoperator
    from datagen.rollout import arena

    cfg = _cfg(trailer=trailer, payload_kg=60.0, friction=0.5, terrain="bumpy", seed=seed, control_dt_s=0.02)
    cfg = dataclasses.replace(cfg, random_castors=True)
    home, _ = arena(Twin(cfg), DatagenConfig())
    tw = Twin(dataclasses.replace(cfg, start=(home[0], home[1], 0.0)))
    obs = tw.reset()
    op = Teleoperator(tw.params, np.random.default_rng(seed), ExcitationConfig(), 0.1, home, 10.0)
    m, d, w = tw.model, tw.data, tw.ids.trailer_wheels
    bodies = [int(m.dof_bodyid[s]) for s in w.spin_dofs]
    res = np.zeros(6)
    bad, n, worst = 0, 0, 0.0
    v = delta = 0.0
    for k in range(round(seconds / 0.02)):
        if k % 5 == 0:
            v, delta = op.command(obs.t_s, obs.state, obs.hitch_angle_rad)
        obs = tw.step(v, delta)
        loads = tw.wheel_loads_n()
        for i, b in enumerate(bodies):
            if loads[i] < 1.0:
                continue
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, res, 0)
            along = d.xmat[m.body_parentid[b]].reshape(3, 3)[:, 0]  # the wheel plane's rolling direction
            e = abs(float(d.qvel[w.spin_dofs[i]]) * w.radii_m[i] - float(res[3:] @ along))
            worst = max(worst, e)
            bad += e > 1.0
            n += 1
    return bad, n, worst


@pytest.mark.slow
@pytest.mark.parametrize("trailer", ["platform_trolley", "flight_case", "suitcase", "luggage_cart"])
def test_loaded_trailer_wheels_roll_over_paver_edges(trailer: str) -> None:
    """No more than 0.02 % of loaded-wheel samples spin over 1 m/s faster or slower than the ground (60 s, 60 kg,
    pavers). Measured (seeds 1-3): 0 of ~27000 for every trailer, worst 0.12-0.61 m/s; before the elliptic cone
    and the tyres' vertical stiffness 0.004 / 0.27 / 0.017 / 0.11 % (trolley, flight case, suitcase, cart), worst
    1.7-6.9 m/s."""
    bad, n, worst = _spin_ups(trailer, seed=1)
    assert n > 6000  # of 12000 wheel samples (the rest in the air or under 1 N: a rigid trailer rocks on pavers)
    assert bad <= 0.0002 * n, (bad, n, worst)


def test_the_substeps_change_nothing_away_from_the_limits() -> None:
    """A gentle turn (hitch well inside its stop, below the speed limit): bit-identical with and without them."""

    def run(n: int) -> np.ndarray:
        tw = Twin(_cfg(trailer="flight_case", payload_kg=20.0, limit_substeps=n))
        tw.reset()
        states = [tw.step(0.6, 0.3 if i > 10 else 0.0).state_true for i in range(80)]
        return np.concatenate([np.ravel(states), tw.data.qpos])

    np.testing.assert_array_equal(run(1), run(4))
