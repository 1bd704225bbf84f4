"""Scenario TOML parsing and validation (docs/architecture.md "Scenario (TOML)")."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from stand_ins import stand_in_params

from nav.scenario import Scenario, ScenarioError, check_scenario_geometry, load_scenario, parse_scenario
from twin.config import BoxObstacle, CircleObstacle
from twin.params import SystemParams

REPO = Path(__file__).resolve().parents[1]

GOOD = """
name = "corridor"
trailer = "platform_trolley"
payload_kg = 20.0
friction = 0.8
terrain = "flat"
time_limit_s = 120.0
start = { x = 0.0, y = 0.0, yaw = 0.0 }
goal  = { x = 40.0, y = 5.0, yaw = 0.0, tolerance_m = 0.5 }
[[obstacles]]
type = "circle"
x = 10.0
y = 0.5
r = 0.4
[[obstacles]]
type = "box"
x = 15.0
y = -2.0
yaw = 0.3
length = 2.0
width = 0.5
[[dynamic]]
r = 0.3
speed = 1.0
waypoints = [[20.0, -3.0], [20.0, 3.0]]
loop = true
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _params(**kw) -> SystemParams:
    """A plausible parameter record (test data; the real one comes from the compiled MJCF), without a speed ramp."""
    return stand_in_params(**{"max_accel_m_s2": None, **kw})


def test_good_file_parses_into_frozen_scenario(tmp_path):
    sc = load_scenario(_write(tmp_path, GOOD), check_geometry=False)
    assert isinstance(sc, Scenario)
    assert sc.name == "corridor" and sc.trailer == "platform_trolley"
    assert sc.payload_kg == 20.0 and sc.time_limit_s == 120.0
    assert (sc.start.x, sc.start.y, sc.start.yaw) == (0.0, 0.0, 0.0)
    assert (sc.goal.x, sc.goal.y, sc.goal.tolerance_m) == (40.0, 5.0, 0.5)
    assert sc.obstacles[0] == CircleObstacle(x=10.0, y=0.5, r=0.4)
    assert isinstance(sc.obstacles[1], BoxObstacle) and sc.obstacles[1].yaw == 0.3
    assert sc.dynamic[0].waypoints == ((20.0, -3.0), (20.0, 3.0)) and sc.dynamic[0].loop
    with pytest.raises(AttributeError):
        sc.trailer = "suitcase"  # frozen


def test_defaults_and_name_from_file(tmp_path):
    sc = load_scenario(
        _write(
            tmp_path,
            """
        trailer = "suitcase"
        start = { x = 0.0, y = 0.0 }
        goal = { x = 5.0, y = 0.0 }
        """,
            "my_course.toml",
        ),
        check_geometry=False,
    )
    assert sc.name == "my_course"
    assert sc.terrain == "flat" and sc.friction == 0.8 and sc.payload_kg == 0.0
    assert sc.goal.tolerance_m == 0.5 and sc.start.yaw == 0.0
    assert sc.obstacles == () and sc.dynamic == ()


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda t: t.replace('trailer = "platform_trolley"', 'trailer = "wheelbarrow"'), "trailer"),
        (lambda t: t.replace('trailer = "platform_trolley"\n', ""), "trailer"),
        (lambda t: t.replace('terrain = "flat"', 'terrain = "lava"'), "terrain"),
        (lambda t: t.replace("goal  = { x = 40.0, y = 5.0, yaw = 0.0, tolerance_m = 0.5 }\n", ""), "goal"),
        (lambda t: t.replace("start = { x = 0.0, y = 0.0, yaw = 0.0 }", "start = { x = 0.0, yaw = 0.0 }"), "start.y"),
        (lambda t: t.replace("r = 0.4", "r = -0.4"), "obstacles[0].r"),
        (lambda t: t.replace("tolerance_m = 0.5", "tolerance_m = 0.0"), "goal.tolerance_m"),
        (lambda t: t.replace("tolerance_m = 0.5", "tolerence_m = 0.5"), "goal.tolerence_m"),
        (lambda t: t.replace('type = "box"', 'type = "cone"'), "obstacles[1].type"),
        (lambda t: t.replace("length = 2.0", "length = 0"), "obstacles[1].length"),
        (lambda t: t.replace("payload_kg = 20.0", "payload_kg = -1.0"), "payload_kg"),
        (lambda t: t.replace("payload_kg = 20.0", 'payload_kg = "heavy"'), "payload_kg"),
        (lambda t: t.replace("time_limit_s = 120.0", "time_limit_s = 0.0"), "time_limit_s"),
        (
            lambda t: t.replace("waypoints = [[20.0, -3.0], [20.0, 3.0]]", "waypoints = [[20.0, -3.0]]"),
            "dynamic[0].waypoints",
        ),
        (lambda t: t.replace("speed = 1.0", "speed = -1.0"), "dynamic[0].speed"),
        (lambda t: t.replace("loop = true", 'loop = "yes"'), "dynamic[0].loop"),
        (lambda t: "speeed = 3\n" + t, "speeed"),
        (lambda t: t + "\nspeeed = 3\n", "dynamic[0].speeed"),
    ],
)
def test_bad_field_is_one_line_naming_file_and_field(tmp_path, edit, field):
    path = _write(tmp_path, edit(textwrap.dedent(GOOD)))
    with pytest.raises(ScenarioError) as ei:
        load_scenario(path, check_geometry=False)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(str(path) + ": ")
    assert f" {field}:" in msg or f" {field} " in msg, msg


def test_unreadable_and_invalid_toml(tmp_path):
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "trailer = = 3"))


def test_nav_overrides_are_checked(tmp_path):
    sc = parse_scenario(
        {
            "trailer": "suitcase",
            "start": {"x": 0, "y": 0},
            "goal": {"x": 5, "y": 0},
            "nav": {"loop": {"cruise_speed_m_s": 0.5}},
        },
        "x.toml",
    )
    assert sc.nav == {"loop": {"cruise_speed_m_s": 0.5}}
    with pytest.raises(ScenarioError, match=r"nav\.optimiser: unknown field"):
        parse_scenario(
            {"trailer": "suitcase", "start": {"x": 0, "y": 0}, "goal": {"x": 5, "y": 0}, "nav": {"optimiser": {}}},
            "x.toml",
        )


def test_nav_loop_override_resolves_and_unknown_key_refused():
    from nav.config import LoopConfig, _override

    lc = _override(LoopConfig(), {"cruise_speed_m_s": 0.5}, "loop", "x.toml")
    assert lc.cruise_speed_m_s == 0.5
    with pytest.raises(ScenarioError, match=r"x.toml: nav\.loop\.cruise: unknown field"):
        _override(LoopConfig(), {"cruise": 0.5}, "loop", "x.toml")


def test_start_inside_obstacle_is_refused():
    p = _params()
    base = {"trailer": "platform_trolley", "start": {"x": 0.0, "y": 0.0}, "goal": {"x": 10.0, "y": 0.0}}
    clear = parse_scenario({**base, "obstacles": [{"x": 3.0, "y": 0.0, "r": 0.3}]}, "s.toml")
    check_scenario_geometry(clear, p)  # 3 m ahead: fine
    # on the vehicle body
    sc = parse_scenario(
        {**base, "obstacles": [{"x": 3.0, "y": 0.0, "r": 0.3}, {"x": 0.3, "y": 0.1, "r": 0.2}]}, "s.toml"
    )
    with pytest.raises(ScenarioError, match=r"s.toml: start: .*obstacles\[1\]"):
        check_scenario_geometry(sc, p)
    # a box over the trailer (straight behind the rear axle, ~1.25 m back)
    tr = -(p.l_fh_m + p.l_hr_m)
    sc = parse_scenario(
        {**base, "obstacles": [{"type": "box", "x": tr, "y": 0.0, "length": 0.2, "width": 0.2}]}, "s.toml"
    )
    with pytest.raises(ScenarioError, match=r"start: .*obstacles\[0\]"):
        check_scenario_geometry(sc, p)
    # a circle just beside the vehicle, not touching it
    sc = parse_scenario({**base, "obstacles": [{"x": 0.3, "y": p.vehicle_width_m / 2 + 0.25, "r": 0.2}]}, "s.toml")
    check_scenario_geometry(sc, p)


def test_goal_inside_obstacle_is_refused():
    p = _params()
    sc = parse_scenario(
        {
            "trailer": "platform_trolley",
            "start": {"x": 0.0, "y": 0.0},
            "goal": {"x": 10.0, "y": 0.0},
            "obstacles": [{"x": 10.2, "y": 0.0, "r": 0.3}],
        },
        "s.toml",
    )
    with pytest.raises(ScenarioError, match=r"s.toml: goal: .*obstacles\[0\]"):
        check_scenario_geometry(sc, p)


def test_shipped_scenarios_parse():
    files = sorted((REPO / "scenarios").glob("*.toml"))
    assert {
        "demo.toml",
        "leg1_suitcase.toml",
        "leg2_trolley_corridor.toml",
        "leg3_flight_case_bumpy.toml",
        "leg4_storage_box_pedestrians.toml",
    } <= {f.name for f in files}
    for f in files:
        sc = load_scenario(f)  # geometry checked against the real SystemParams of its trailer
        assert sc.time_limit_s > 0 and sc.source == str(f)


def test_twin_config_mirrors_scenario(tmp_path):
    import twin.config as tc

    sc = load_scenario(_write(tmp_path, GOOD), check_geometry=False)
    cfg = sc.twin_config()
    assert isinstance(cfg, tc.TwinConfig)
    assert cfg.trailer == "platform_trolley" and cfg.payload_kg == 20.0 and cfg.terrain == "flat"
    assert tuple(cfg.start) == (0.0, 0.0, 0.0)
    assert len(cfg.obstacles) == 2 and isinstance(cfg.obstacles[0], tc.CircleObstacle)
    assert isinstance(cfg.obstacles[1], tc.BoxObstacle) and cfg.obstacles[1].length == 2.0
    assert len(cfg.dynamic) == 1 and cfg.dynamic[0].speed == 1.0


def test_twin_sections_are_validated_on_load(tmp_path):
    base = 'trailer = "suitcase"\nstart = { x = 0.0, y = 0.0 }\ngoal = { x = 5.0, y = 0.0 }\n'
    ok = load_scenario(_write(tmp_path, base + "[noise]\npose_xy_m = 0.02\n", "ok.toml"), check_geometry=False)
    assert ok.twin_config().noise.pose_xy_m == 0.02
    with pytest.raises(ScenarioError, match=r"bad.toml: .*pose_xyz_m"):
        load_scenario(_write(tmp_path, base + "[noise]\npose_xyz_m = 0.02\n", "bad.toml"), check_geometry=False)


# ------------------------------------------------------------------ payload position, rated payload


def test_payload_position_reaches_the_twin_and_the_record(tmp_path):
    text = GOOD.replace("payload_kg = 20.0\n", "payload_kg = 20.0\npayload_position_m = [0.1, -0.05, 0.02]\n")
    sc = load_scenario(_write(tmp_path, text), check_geometry=False)
    assert sc.payload_position_m == (0.1, -0.05, 0.02)
    assert sc.twin_config().payload_position_m == (0.1, -0.05, 0.02)
    assert sc.to_dict()["payload_position_m"] == (0.1, -0.05, 0.02)
    assert load_scenario(_write(tmp_path, GOOD, "d.toml"), check_geometry=False).payload_position_m == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "value, needle",
    [
        ("[0.1, 0.2]", "payload_position_m: must be an array of 3, got [0.1, 0.2]"),
        ('"centre"', "payload_position_m: must be an array, got 'centre'"),
        ("[0.0, 0.0, true]", "payload_position_m[2]: must be a number, got True"),
        ("[0.0, nan, 0.0]", "payload_position_m[1]: must be finite, got nan"),
        ("[0.0, 1e6, 0.0]", "payload_position_m[1] = 1000000.0 is outside [-100000, 100000] m"),
        ("[2.0, 0.0, 0.0]", "payload_position_m (2, 0) m is off the deck"),
        ("[0.0, 0.0, 0.9]", "payload_position_m height 0.9 m must be in [0, 0.5]"),
    ],
)
def test_bad_payload_position_is_one_line_naming_the_field(tmp_path, value, needle):
    text = GOOD.replace("payload_kg = 20.0\n", f"payload_kg = 20.0\npayload_position_m = {value}\n")
    with pytest.raises(ScenarioError) as ei:
        load_scenario(_write(tmp_path, text), check_geometry=False)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(str(tmp_path / "s.toml")) and needle in msg, msg


def test_payload_above_the_trailers_rating_is_refused_naming_both(tmp_path):
    from twin.trailers import rated_payload_kg

    rated = rated_payload_kg("suitcase")
    base = GOOD.replace('trailer = "platform_trolley"', 'trailer = "suitcase"')
    ok = load_scenario(
        _write(tmp_path, base.replace("payload_kg = 20.0", f"payload_kg = {rated}")), check_geometry=False
    )
    assert ok.payload_kg == rated
    with pytest.raises(ScenarioError) as ei:
        load_scenario(
            _write(tmp_path, base.replace("payload_kg = 20.0", f"payload_kg = {rated + 1}")), check_geometry=False
        )
    msg = str(ei.value)
    assert "\n" not in msg and f"above the suitcase's rated payload {rated:g} kg" in msg, msg
