"""The twin's contract: configs, compile-and-survive, determinism, info CLI, bad input, dm_env."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from twin import TERRAINS, TRAILERS, Twin, TwinConfig
from twin.config import (
    PHYSICS_DT_S,
    BoxObstacle,
    CircleObstacle,
    DynamicObstacle,
    FrictionPatch,
    NoiseConfig,
    PushConfig,
)
from twin.errors import TwinConfigError
from twin.params import SystemParams, system_params
from twin.sim import CollisionReport, LaserScan, Observation
from twin.state import IOMEGA, IPSI, IZETA, STATE_DIM

PAYLOADS_KG = (0.0, 20.0)


def _survive(cfg: TwinConfig, seconds: float) -> Twin:
    tw = Twin(cfg)
    tw.reset()
    p = tw.params
    rng = np.random.default_rng(cfg.seed)
    n = int(round(seconds / p.control_dt_s))
    for k in range(n):
        if k % 10 == 0:  # new random in-range command every second
            v = rng.uniform(-p.max_speed_m_s, p.max_speed_m_s)
            delta = rng.uniform(-p.max_steer_rad, p.max_steer_rad)
        o = tw.step(v, delta)
        assert np.all(np.isfinite(o.state)) and np.all(np.isfinite(o.state_true))
    assert np.all(np.isfinite(tw.data.qpos)) and np.all(np.isfinite(tw.data.qvel))
    assert all(int(w.number) == 0 for w in tw.data.warning), [int(w.number) for w in tw.data.warning]
    # the vehicle stayed on its wheels
    assert tw.data.xmat[tw.ids.base_body][8] > 0.8
    return tw


@pytest.mark.parametrize("trailer", TRAILERS)
@pytest.mark.parametrize("terrain", TERRAINS)
def test_each_trailer_and_terrain_survives_random_commands(trailer: str, terrain: str) -> None:
    _survive(TwinConfig(trailer=trailer, terrain=terrain, payload_kg=10.0, seed=2, lidar=False), 15.0)


@pytest.mark.slow
@pytest.mark.parametrize("trailer", TRAILERS)
@pytest.mark.parametrize("payload_kg", PAYLOADS_KG)
@pytest.mark.parametrize("terrain", TERRAINS)
def test_every_combination_survives_60_s(trailer: str, payload_kg: float, terrain: str) -> None:
    _survive(TwinConfig(trailer=trailer, terrain=terrain, payload_kg=payload_kg, seed=1, lidar=True), 60.0)


def _rollout(cfg: TwinConfig, n: int = 80) -> np.ndarray:
    tw = Twin(cfg)
    tw.reset()
    rng = np.random.default_rng(7)
    rows = []
    for _ in range(n):
        o = tw.step(rng.uniform(-0.5, 1.2), rng.uniform(-0.6, 0.6))
        rows.append(np.concatenate([o.state, o.state_true, o.input_meas, [o.hitch_angle_rad]]))
    rows.append(tw.data.qpos.copy()[:STATE_DIM])
    return np.concatenate(rows)


def test_same_seed_is_bit_identical_and_seed_matters() -> None:
    cfg = TwinConfig(
        trailer="flight_case",
        terrain="bumpy",
        payload_kg=15.0,
        seed=3,
        obstacles=(CircleObstacle(3.0, 1.0, 0.3),),
        dynamic=(DynamicObstacle(r=0.3, speed=1.0, waypoints=((5.0, -3.0), (5.0, 3.0))),),
        push=PushConfig(rate_hz=0.5),
        friction_patches=(FrictionPatch(-5, 5, -5, 5, 0.5),),
    )
    a, b = _rollout(cfg), _rollout(cfg)
    assert np.array_equal(a, b)
    c = _rollout(TwinConfig(**{**cfg.__dict__, "seed": 4}))
    assert not np.array_equal(a, c)


def test_observation_contract() -> None:
    tw = Twin(TwinConfig(trailer="platform_trolley", obstacles=(BoxObstacle(4, 0, 0.3, 1.0, 0.5),)))
    o = tw.reset()
    assert isinstance(o, Observation) and o.t_s == 0.0 and tw.time_s == 0.0
    assert o.state.shape == (5,) and o.state_true.shape == (5,) and o.input_meas.shape == (2,)
    assert isinstance(o.scan, LaserScan) and o.scan.ranges.shape == (360,)
    assert o.scan.range_min_m == 0.3 and o.scan.range_max_m == 20.0
    assert math.isclose(o.scan.angle_increment_rad * len(o.scan.ranges), 2 * math.pi)
    o = tw.step(0.5, 0.2)
    assert math.isclose(o.t_s, 0.1) and np.allclose(o.input_cmd, [0.5, 0.2])
    assert o.scan is not None  # 10 Hz LiDAR at a 10 Hz control step
    o = tw.step(9.0, -3.0)  # clipped to the limits
    assert np.allclose(o.input_cmd, [tw.params.max_speed_m_s, -tw.params.max_steer_rad])
    assert np.allclose(tw.state_true(), o.state_true)
    assert isinstance(tw.collision_report(), CollisionReport)
    assert isinstance(tw.model, mujoco.MjModel) and isinstance(tw.data, mujoco.MjData)


def test_measurements_are_noisy_like_the_sensors() -> None:
    tw = Twin(TwinConfig(trailer="flight_case", lidar=False, seed=5))
    tw.reset()
    err = []
    for _ in range(100):
        o = tw.step(0.5, 0.1)
        err.append(o.state - o.state_true)
    err = np.array(err)
    n = tw.cfg.noise
    assert 0.3 * n.imu_yaw_rate_rad_s < np.std(err[:, IOMEGA]) < 3 * n.imu_yaw_rate_rad_s
    assert 0.3 * n.pose_yaw_rad < np.std(err[:, IPSI]) < 3 * n.pose_yaw_rad
    assert np.all(np.abs(err[:, IZETA]) < 0.1)


def test_pushes_and_dynamic_obstacles_act() -> None:
    base = TwinConfig(
        trailer="flight_case",
        lidar=True,
        noise=NoiseConfig.zero(),
        dynamic=(DynamicObstacle(r=0.3, speed=1.0, waypoints=((3.0, -2.0), (3.0, 2.0))),),
    )
    tw = Twin(base)
    tw.reset()
    y0 = tw.data.mocap_pos[0, 1]
    for _ in range(10):
        tw.step(0.0, 0.0)
    assert abs(tw.data.mocap_pos[0, 1] - y0 - 1.0) < 0.05  # 1 m/s for 1 s along the waypoints
    pushed = Twin(TwinConfig(**{**base.__dict__, "push": PushConfig(rate_hz=5.0, force_n=40.0)}))
    calm = Twin(base)
    swing = {}
    for tw in (pushed, calm):
        tw.reset()
        rates = []
        for k in range(30):
            o = tw.step(0.5, 0.0)
            if k >= 15:  # past the castors' swivel to trail from their random parked angles
                rates.append(abs(o.state_true[IOMEGA]))
        swing[tw is pushed] = float(np.mean(rates))
    # castor dry friction holds a calm case's yaw (it may crab at a small hitch angle after the start,
    # twin.castors); 40 N pushes at 5 Hz keep swinging it
    assert swing[True] > 5 * (swing[False] + 1e-4)


def test_friction_patch_lowers_traction() -> None:
    def spin(patches) -> float:
        tw = Twin(TwinConfig(trailer="flight_case", lidar=False, friction_patches=patches))
        tw.reset()
        for _ in range(10):  # accelerating at the 1 m/s^2 ramp needs more traction than mu = 0.1 gives
            tw.step(1.5, 0.0)
        d, p = tw.data, tw.params
        wheel = 0.5 * p.wheel_radius_m * (d.qvel[tw.ids.rear_wheel_dof[0]] + d.qvel[tw.ids.rear_wheel_dof[1]])
        return wheel - float(d.qvel[tw.ids.root_dof])  # wheel surface speed minus ground speed

    assert spin((FrictionPatch(-10, 10, -10, 10, 0.1),)) > spin(()) + 0.05


# ------------------------------------------------------------------ parameters and the info CLI


def test_system_params_are_read_from_the_model() -> None:
    p = system_params("platform_trolley")
    assert isinstance(p, SystemParams)
    assert abs(p.wheelbase_m - 0.549) < 1e-9 and abs(p.front_track_m - 0.492) < 1e-9
    assert abs(p.rear_track_m - 0.504) < 1e-9 and abs(p.wheel_radius_m - 0.13) < 1e-9
    assert abs(p.vehicle_mass_kg - 43.6) < 1e-6 and abs(p.max_steer_rad - 0.6458) < 1e-9
    assert p.timestep_s == PHYSICS_DT_S and p.control_dt_s == 0.1
    for t in TRAILERS:
        q = system_params(t)
        assert q.l_hr_m > q.trailer_length_m / 2 and q.l_fh_m > q.vehicle_rear_overhang_m
        assert q.total_mass_kg == pytest.approx(q.vehicle_mass_kg + q.trailer_mass_kg, abs=1e-9)


@pytest.mark.parametrize("trailer", TRAILERS)
def test_info_20_kg_payload_adds_exactly_20_kg(trailer: str) -> None:
    def info(payload: str) -> dict:
        out = subprocess.run(
            [sys.executable, "-m", "twin", "info", "--trailer", trailer, "--payload", payload],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        return json.loads(out)

    a, b = info("0"), info("20")
    for key in (
        "trailer",
        "wheelbase_m",
        "l_fh_m",
        "l_hr_m",
        "vehicle_mass_kg",
        "trailer_mass_kg",
        "payload_kg",
        "total_mass_kg",
        "timestep_s",
    ):
        assert key in a
    assert b["total_mass_kg"] - a["total_mass_kg"] == pytest.approx(20.0, abs=1e-9)
    assert b["payload_kg"] == 20.0 and b["trailer_mass_kg"] == a["trailer_mass_kg"]


def test_payload_mass_is_in_the_dynamics() -> None:
    tw = Twin(TwinConfig(trailer="flight_case", payload_kg=20.0, lidar=False))
    # the tow bar's subtree: bar + trailer + payload (trailer_mass_kg includes the bar)
    assert float(tw.model.body_subtreemass[tw.ids.tow_bar_body]) == pytest.approx(tw.params.trailer_mass_kg + 20.0)
    tw.set_payload(5.0)
    assert float(tw.model.body_subtreemass[tw.ids.tow_bar_body]) == pytest.approx(tw.params.trailer_mass_kg + 5.0)
    assert tw.params.payload_kg == 5.0


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"trailer": "wheelbarrow"}, ["wheelbarrow", *TRAILERS]),
        ({"payload_kg": -1.0}, ["payload_kg = -1.0 is outside [0, 300] kg"]),
        ({"terrain": "sand"}, ["sand", *TERRAINS]),
        ({"physics_dt_s": 0.005}, ["physics_dt_s"]),
    ],
)
def test_bad_config_is_refused_with_one_line(kw: dict, words: list[str]) -> None:
    with pytest.raises(TwinConfigError) as e:
        TwinConfig(**kw)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words)
    assert isinstance(e.value, ValueError)


def test_system_params_refuses_bad_input() -> None:
    with pytest.raises(TwinConfigError, match="platform_trolley"):
        system_params("cart")
    with pytest.raises(TwinConfigError, match="payload"):
        system_params("suitcase", -5)


@pytest.mark.parametrize(
    "args, words",
    [
        (["info", "--trailer", "cart"], ["cart", *TRAILERS]),
        (["info", "--trailer", "suitcase", "--payload", "-3"], ["payload"]),
        (["view", "--trailer", "suitcase", "--terrain", "moon"], ["moon", *TERRAINS]),
    ],
)
def test_cli_bad_input_one_line_nonzero(args: list[str], words: list[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "twin", *args], capture_output=True, text=True)
    assert r.returncode != 0 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words)


def test_view_without_display_says_so() -> None:
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(
        [sys.executable, "-m", "twin", "view", "--trailer", "flight_case"], capture_output=True, text=True, env=env
    )
    assert r.returncode != 0 and "display" in r.stderr.lower() and len(r.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------ dm_env


def test_dm_env_adapter() -> None:
    import dm_env
    from dm_env import test_utils  # noqa: F401  (ships with dm_env)

    from twin.env import TrailerEnv

    env = TrailerEnv(TwinConfig(trailer="suitcase", obstacles=(CircleObstacle(6, 0, 0.3),)), episode_steps=5)
    assert isinstance(env, dm_env.Environment)
    ts = env.reset()
    assert ts.first()
    spec = env.observation_spec()
    for key, s in spec.items():
        s.validate(ts.observation[key])
    a = env.action_spec()
    steps = 0
    while not ts.last():
        ts = env.step(np.clip([0.5, 0.1], a.minimum, a.maximum))
        steps += 1
    assert steps == 5 and ts.discount == 1.0  # truncated at the episode length
    assert env.step([0.0, 0.0]).first()


def test_bench_function_returns_the_contract_keys() -> None:
    from benchmarks.twin_bench import run_twin_bench

    out = run_twin_bench(sim_s=1.0, repeats=1, trailers=("suitcase",))
    assert set(out) == {"suitcase"}
    r = out["suitcase"]
    assert {"rtf", "overhead_vs_mj_step", "rtf_cpu", "overhead_vs_mj_step_cpu"} <= set(r) and r["rtf"] > 0
    # the twin cannot cost less than the physics it runs; checked on CPU time, since the wall-clock
    # ratio of a 1 s run on a shared machine is dominated by other processes' time slices
    assert r["overhead_vs_mj_step"] > 0 and r["overhead_vs_mj_step_cpu"] >= 0.8


# ---------------------------------------------------------------- explicit contact pairs (performance)


def _bitmask_pairs(m: mujoco.MjModel) -> set[tuple[int, int]]:
    """Geom pairs MuJoCo's default filtering lets collide: bitmasks, same weld body, parent filter."""
    weld, parent = m.body_weldid, m.body_parentid
    out = set()
    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            if not (m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]):
                continue
            wa, wb = weld[m.geom_bodyid[a]], weld[m.geom_bodyid[b]]
            if wa == wb:
                continue
            if wa and wb and (wa == weld[parent[wb]] or wb == weld[parent[wa]]):
                continue
            if m.geom_type[a] in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD) and m.geom_type[b] in (
                mujoco.mjtGeom.mjGEOM_PLANE,
                mujoco.mjtGeom.mjGEOM_HFIELD,
            ):
                continue  # no collision function (and both are static anyway)
            out.add((a, b))
    return out


@pytest.mark.parametrize("terrain", TERRAINS)
def test_explicit_pairs_are_the_bitmask_contacts_with_the_same_parameters(terrain: str, monkeypatch) -> None:
    import twin.compose as C

    cfg = TwinConfig(
        trailer="platform_trolley",
        terrain=terrain,
        friction=0.6,
        lidar=False,
        obstacles=(CircleObstacle(0.8, 0.0, 0.3), BoxObstacle(-0.9, 0.35, 0.2, 0.6, 0.3)),
        dynamic=(DynamicObstacle(r=0.3, speed=0.5, waypoints=((3.0, 0.0), (5.0, 0.0))),),
    )
    new, ids = C.compile_model(cfg)
    monkeypatch.setattr(C, "_explicit_contact_pairs", lambda spec: None)
    old, old_ids = C.compile_model(cfg)
    C.apply_friction(old, old_ids, cfg.friction)
    assert new.npair > 0 and not new.geom_contype.any() and not new.geom_conaffinity.any()
    pairs = {tuple(sorted((int(a), int(b)))) for a, b in zip(new.pair_geom1, new.pair_geom2, strict=False)}
    # robot geoms with robot geoms or obstacles with obstacles: no dofs meet or none existed before
    robot = set(ids.vehicle_collision_geoms + ids.trailer_collision_geoms + ids.ground_contact_geoms)
    # vehicle vs trailer is contact-free by design (jackknife is the hitch stop, twin/collision.py); with the
    # tow bar as its own body MuJoCo's parent filter no longer drops those pairs, the explicit list does
    veh, trl = set(ids.vehicle_collision_geoms), set(ids.trailer_collision_geoms)
    relevant = {
        p
        for p in _bitmask_pairs(old)
        if robot & set(p) and not ((p[0] in veh and p[1] in trl) or (p[0] in trl and p[1] in veh))
    }
    assert pairs == relevant
    # same contacts, same parameters: one forward pass with the chassis and the deck inside obstacles
    dn, do = mujoco.MjData(new), mujoco.MjData(old)
    for m, d in ((new, dn), (old, do)):
        mujoco.mj_resetData(m, d)
        d.qpos[ids.root_qpos + 2] = 0.1295
        d.qpos[ids.root_qpos + 3] = 1.0
        mujoco.mj_forward(m, d)

    def contacts(d):
        c = d.contact
        return sorted((tuple(sorted(c.geom[i])), i) for i in range(d.ncon) if robot & set(c.geom[i]))

    cn, co = contacts(dn), contacts(do)
    assert [g for g, _ in cn] == [g for g, _ in co]
    touching = {o for g, _ in cn for o in g if o in ids.obstacle_geoms}
    assert len(touching) == 2  # both obstacles, one against the chassis and one against the deck
    for f in ("dist", "friction", "solref", "solimp", "mu", "dim", "pos", "frame"):
        a = np.array([getattr(dn.contact, f)[i] for _, i in cn])
        b = np.array([getattr(do.contact, f)[i] for _, i in co])
        if f == "solref":  # the trailer tyres' pairs carry their stiffness (twin.supports), the rest are mixed
            keep = np.array([not set(g) & set(ids.trailer_wheels.tyre_geoms) for g, _ in cn])
            a, b = a[keep], b[keep]
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=f)
    # ... whose friction rows keep the tyre geom's own (MJCF) solref
    tyre_pairs = [
        p
        for p in range(new.npair)
        if {int(new.pair_geom1[p]), int(new.pair_geom2[p])} & set(ids.trailer_wheels.tyre_geoms)
    ]
    assert tyre_pairs
    for p in tyre_pairs:
        tyre = int(new.pair_geom1[p]) if new.pair_geom1[p] in ids.trailer_wheels.tyre_geoms else int(new.pair_geom2[p])
        np.testing.assert_array_equal(new.pair_solreffriction[p], old.geom_solref[tyre])


def test_friction_reaches_the_ground_pairs() -> None:
    tw = Twin(TwinConfig(trailer="storage_box", lidar=False))
    tw.set_friction(0.5)
    m, ids = tw.model, tw.ids
    for k, g in enumerate(ids.ground_contact_geoms):
        assert np.all(m.pair_friction[list(ids.ground_contact_pairs[k]), :2] == m.geom_friction[g, 0])
    skid = [g for g in ids.ground_contact_geoms if m.geom(g).name.startswith("trailer/skid")][0]
    assert m.geom_friction[skid, 0] == pytest.approx(0.5 * 0.45)  # skid material factor (storage_box.xml)
