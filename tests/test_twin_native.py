"""The twin's compiled per-tick logic (twin.native, twin/substep.c) against the Python path, its oracle: the same
rollouts bit for bit, for every trailer on the flat floor and the pavers, with and without the parts that stay in
Python around the C calls; and the fallback when the compiled part is refused or cannot be built."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from twin import TRAILERS
from twin import gap as G
from twin import native as tnative
from twin.config import CircleObstacle, DynamicObstacle, FrictionPatch, PushConfig, TwinConfig
from twin.latency import ErrorSources
from twin.sim import Twin, quiet_mujoco_warnings


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    if not tnative.available("auto"):
        pytest.skip(f"twin sub-steps cannot be compiled here: {tnative._STATE['error']}")


def _record(tw: Twin, obs, contacts: list) -> np.ndarray:
    """Everything a rollout leaves behind at one tick: physics state, actuation, the model's per-tick written
    parameters, the observation, tyre loads, health and collisions."""
    d, m = tw.data, tw.model
    h, c = tw.health_report(), tw.collision_report()
    contacts.append(c.contacts)
    scan = obs.scan.ranges if obs.scan is not None else np.zeros(0)
    sl = tw.slider
    feet = [] if sl is None else [*sl.loads_n, *sl.slip_m_s.ravel(), sl.n_refresh, sl.n_all_loaded]
    return np.concatenate(
        [
            [d.time],
            d.qpos,
            d.qvel,
            d.ctrl,
            d.act,
            d.actuator_force,
            m.dof_frictionloss,
            m.geom_friction[:, 0],
            m.pair_friction[:, :2].ravel(),
            m.eq_data[:, 1],
            m.actuator_biasprm[:, 2],
            m.actuator_forcerange.ravel(),
            obs.state,
            obs.state_true,
            obs.input_cmd,
            obs.input_meas,
            scan,
            tw.wheel_loads_n(),
            feet,
            [h.slip_speed_m_s, h.stall_time_s, h.slip_time_s, c.collision, c.self_collision],
            [tw._low.v_ref, tw._low.delta_ref, tw._low.i_l, tw._low.i_r],
        ]
    )


def _rollout(cfg: TwinConfig, compiled: str, ticks: int, events=None) -> tuple[np.ndarray, list]:
    tw = Twin(cfg, compiled=compiled)
    assert (tw._native is not None) == (compiled == "c")
    rng = np.random.default_rng(7)
    rows: list[np.ndarray] = []
    contacts: list[tuple[str, ...]] = []
    for k in range(ticks):
        if events is not None:
            events(tw, k)
        v = 0.0 if ticks // 3 <= k < ticks // 2 else float(rng.uniform(-0.3, 1.2))  # a stop in the middle
        rows.append(_record(tw, tw.step(v, float(rng.uniform(-0.5, 0.5))), contacts))
    return np.array(rows), contacts


def _assert_same(cfg: TwinConfig, ticks: int = 40, events=None) -> list:
    """The latched contacts of the (equal) rollouts, per tick."""
    (a, ca), (b, cb) = _rollout(cfg, "python", ticks, events), _rollout(cfg, "c", ticks, events)
    assert a.shape == b.shape
    assert ca == cb
    if not np.array_equal(a, b):
        row = int(np.argmax((a != b).any(axis=1)))
        raise AssertionError(f"compiled rollout departs from the Python one at tick {row}")
    return ca


@pytest.mark.parametrize("terrain", ["flat", "bumpy"])
@pytest.mark.parametrize("trailer", TRAILERS)
def test_compiled_rollout_equals_python(trailer: str, terrain: str) -> None:
    # open floor: whole control ticks in one C call
    _assert_same(TwinConfig(trailer=trailer, terrain=terrain, payload_kg=10.0, seed=2))


@pytest.mark.parametrize("trailer", TRAILERS)
def test_compiled_rollout_equals_python_near_obstacles(trailer: str) -> None:
    # obstacles in reach, one in the way: the contact latch runs in C after each low-level tick's physics
    obstacles = (CircleObstacle(x=1.2, y=0.0, r=0.3),) + tuple(
        CircleObstacle(x=2.5 + 2.0 * i, y=(-1.0) ** i * 0.8, r=0.4) for i in range(2)
    )
    contacts = _assert_same(TwinConfig(trailer=trailer, payload_kg=5.0, obstacles=obstacles, seed=4), ticks=50)
    assert any(contacts)  # the latch latched something


@pytest.mark.parametrize("trailer", ["flight_case", "storage_box"])
def test_compiled_rollout_equals_python_with_python_hooks(trailer: str) -> None:
    # friction patches, a walker, pushes, a worn specimen (grip patches, swivel spread) and the robot's errors
    cfg = TwinConfig(
        trailer=trailer,
        terrain="bumpy",
        payload_kg=15.0,
        seed=5,
        friction_patches=(FrictionPatch(x_min=0.5, x_max=3.0, y_min=-2.0, y_max=2.0, friction=0.4),),
        dynamic=(DynamicObstacle(r=0.3, speed=0.8, waypoints=((3.0, -2.0), (3.0, 2.0))),),
        push=PushConfig(rate_hz=2.0, force_n=40.0),
        errors=ErrorSources.robot(),
        gap=G.load("worn"),
    )
    _assert_same(cfg, ticks=40)


def test_compiled_rollout_equals_python_after_payload_and_friction_changes() -> None:
    def events(tw: Twin, k: int) -> None:
        if k == 10:
            tw.set_payload(25.0, (0.05, 0.0, 0.0))
        if k == 15:
            tw.reset()
        if k == 20:
            tw.set_friction(0.5)

    _assert_same(TwinConfig(trailer="luggage_cart", payload_kg=10.0, seed=1), ticks=35, events=events)


def test_compiled_slider_checks_condim_in_python() -> None:
    # feet that can also touch through the collision bitmasks need the per-refresh condim check: Python refreshes them
    tw = Twin(TwinConfig(trailer="storage_box"), compiled="c")
    assert tw.slider is not None and not tw.slider.check_dims and tw._native is not None and tw._native.feet
    tw.slider._check_dims = True
    tw._native = tw._make_native()
    assert not tw._native.feet
    n0 = tw.slider.n_refresh
    tw.step(0.5, 0.0)
    assert tw.slider.n_refresh == n0 + tw._n_sub


def test_compiled_part_moves_the_physics() -> None:
    # the equality above cannot pass by both paths running Python: the compiled twin's Python update is never called
    tw = Twin(TwinConfig(trailer="platform_trolley"), compiled="c")
    calls = []
    tw._low.update = lambda *a: calls.append(a)  # type: ignore[method-assign]
    x0 = tw.state_true()[0]
    for _ in range(20):
        tw.step(0.8, 0.0)
    assert calls == [] and tw.state_true()[0] - x0 > 0.5


def test_mujoco_fatal_error_in_the_c_call_raises() -> None:
    # MuJoCo's arena overflowing inside the C call raises mujoco.FatalError (as the bindings do), not exit(1)
    quiet_mujoco_warnings()
    ball = '<body pos="{x} 0 {z}"><freejoint/><geom size=".1"/></body>'
    balls = "".join(ball.format(x=0.05 * i, z=0.1 + 0.19 * i) for i in range(30))
    joints = "".join(f'<body><joint name="j{i}" axis="0 0 1"/><geom size=".1" contype="0"/>' for i in range(6))
    motors = "".join(f'<motor joint="j{i}"/>' for i in range(6))
    xml = (
        '<mujoco><size memory="60K"/><worldbody><geom type="plane" size="5 5 .1"/>'
        f'<body pos="3 3 1">{joints}{"</body>" * 6}<geom size=".1" contype="0"/></body>{balls}</worldbody>'
        f"<actuator>{motors}</actuator></mujoco>"
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    ints = dict.fromkeys(tnative._INTS, 0)
    ints.update(sub=1, fine=1, sa_l=0, sa_r=1, pa_l=2, pa_r=3, ia_l=4, ia_r=5, wd_l=0, wd_r=1, base_body=1)
    doubles = dict.fromkeys(tnative._DOUBLES, 1.0)
    doubles.update(dt=float(m.opt.timestep), dt_fine=float(m.opt.timestep))
    nat = tnative.NativeSteps(m, d, ints, doubles, [], [])
    with pytest.raises(mujoco.FatalError, match="out of memory"):
        nat.substeps(300, 0.5, 0.1)  # 30 touching balls: more contacts than the arena holds
    # outside the C call, the bindings' own error path is as it was
    mujoco.mj_resetData(m, d)
    with pytest.raises(mujoco.FatalError, match="out of memory"):
        mujoco.mj_step(m, d, nstep=300)


def test_python_forced_by_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(tnative.ENV, "python")
    assert Twin(TwinConfig(trailer="suitcase"))._native is None
    monkeypatch.setenv(tnative.ENV, "c")
    assert Twin(TwinConfig(trailer="suitcase"))._native is not None
    monkeypatch.setenv(tnative.ENV, "fast")
    with pytest.raises(ValueError, match=tnative.ENV):
        Twin(TwinConfig(trailer="suitcase"))


def test_build_failure_falls_back_with_one_line(
    monkeypatch: pytest.MonkeyPatch, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("TRAILER_TWIN_CACHE", str(tmp_path))  # a cache miss ...
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))  # ... that cannot be built
    saved = dict(tnative._STATE)
    tnative.reset()
    try:
        with pytest.raises(RuntimeError, match="twin: compiled sub-steps unavailable"):
            tnative.available("c")
        cfg = TwinConfig(trailer="suitcase", payload_kg=10.0, seed=3)
        tw = Twin(cfg, compiled="auto")
        err = capsys.readouterr().err.strip().splitlines()
        assert tw._native is None
        assert len(err) == 1 and "using the Python path" in err[0] and tnative.ENV in err[0]
        Twin(cfg, compiled="auto")
        assert capsys.readouterr().err == ""  # said once per process
        obs = tw.step(0.5, 0.1)
        assert obs.t_s > 0
    finally:
        tnative._STATE.clear()
        tnative._STATE.update(saved)
    # the Python path it fell back to is the oracle: the same tick as the compiled twin's
    a, b = Twin(cfg, compiled="python"), Twin(cfg, compiled="c")
    assert np.array_equal(a.step(0.5, 0.1).state_true, b.step(0.5, 0.1).state_true)


def test_native_layout_matches_source() -> None:
    # the enums of twin/substep.c and twin.native's slot names describe the same arrays, in the same order
    src = tnative._source()
    for prefix, names in (("I", tnative._INTS), ("D", tnative._DOUBLES)):
        block = re.search(r"enum \{\s*(" + prefix + r"_[A-Z0-9_]+.*?)" + prefix + r"_HEAD", src, re.S)
        assert block is not None
        body = re.sub(r"/\*.*?\*/", "", block.group(1), flags=re.S)
        assert re.findall(prefix + r"_([A-Z0-9_]+)", body) == [n.upper() for n in names]
