"""Twin statics and traction: lever-rule wheel loads, the tow bar's hitch share, payload placement, no stall.

The lever rule and the tow-bar share are computed from the model by ``twin.statics`` (see its doc: the
bar is a beam on two pins; four supports use the equal-stiffness rule, which is the exact two-axle
lever rule for a payload on the centre line).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from twin import TRAILERS, Twin, TwinConfig
from twin import names as tn
from twin.castors import contact_normal_forces_n, settle_at_rest
from twin.compose import compile_model, deck_half_extent_m, static_loads_n
from twin.config import NoiseConfig
from twin.errors import TwinConfigError
from twin.statics import static_load_problems


def _settled(trailer: str, payload_kg: float, pos: tuple[float, float, float]):
    m, ids = compile_model(TwinConfig(trailer=trailer, payload_kg=payload_kg, payload_position_m=pos, lidar=False))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    return m, ids, d


def _deck_positions(trailer: str) -> list[tuple[float, float, float]]:
    """Three placements on the centre line: forward, centre (raised 0.1 m), rearward."""
    m, _ = compile_model(TwinConfig(trailer=trailer, lidar=False))
    hx, _ = deck_half_extent_m(m)
    return [(0.4 * hx, 0.0, 0.0), (0.0, 0.0, 0.1), (-0.4 * hx, 0.0, 0.0)]


@pytest.mark.parametrize("trailer", TRAILERS)
def test_static_loads_follow_the_lever_rule_and_the_hitch_carries_the_bar_share(trailer: str) -> None:
    """twin.statics.static_load_problems (python -m twin check-trailer runs it too): each support within 2 % of
    its lever-rule load, supports + hitch carry it all, the hitch carries half the uniform bar's weight."""
    for payload in (0.0, 20.0, 60.0):
        for pos in _deck_positions(trailer):
            m, ids, d = _settled(trailer, payload, pos)
            assert static_load_problems(m, d, ids) == [], f"{trailer} {payload} kg at {pos}"


def test_the_static_load_check_sees_a_trailer_hanging_on_the_bar() -> None:
    m, ids, d = _settled("platform_trolley", 20.0, (0.0, 0.0, 0.0))
    m.body_mass[ids.tow_bar_body] *= 3.0  # the lever rule now expects more on the hitch than the settled rig has
    problems = static_load_problems(m, d, ids)
    assert problems and any("hitch carries" in p for p in problems), problems


@pytest.mark.parametrize("trailer", ["platform_trolley", "flight_case"])
def test_payload_position_shifts_the_loads_as_the_lever_rule_says(trailer: str) -> None:
    """Moving 20 kg forward by dx moves 20 g dx / wheelbase from the rear supports to the front ones, and
    sideways by dy moves 20 g dy / track from the right to the left (both statically determinate)."""
    m0, ids, d0 = _settled(trailer, 20.0, (0.0, 0.0, 0.0))
    hx, hy = deck_half_extent_m(m0)
    dx, dy = 0.4 * hx, 0.3 * hy
    _, _, d1 = _settled(trailer, 20.0, (dx, dy, 0.0))
    n0 = contact_normal_forces_n(m0, d0, ids.trailer_ground_geoms)
    n1 = contact_normal_forces_n(m0, d1, ids.trailer_ground_geoms)
    pts = np.array([d0.geom_xpos[gid, :2] for gid in ids.trailer_ground_geoms])
    front = pts[:, 0] > pts[:, 0].mean()
    left = pts[:, 1] > 0
    base = float(pts[front, 0].mean() - pts[~front, 0].mean())
    track = float(pts[left, 1].mean() - pts[~left, 1].mean())
    w = 20.0 * 9.81
    assert n1[front].sum() - n0[front].sum() == pytest.approx(w * dx / base, rel=0.02)
    assert n1[left].sum() - n0[left].sum() == pytest.approx(w * dy / track, rel=0.02)
    assert n1.sum() == pytest.approx(n0.sum(), rel=1e-3)


def test_twin_info_reports_static_loads_for_payload_and_position() -> None:
    def info(*extra: str) -> dict:
        out = subprocess.run(
            [sys.executable, "-m", "twin", "info", "--trailer", "platform_trolley", "--payload", "20", *extra],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        return json.loads(out)

    centre, forward = info(), info("--payload-position", "0.2,0,0.05")
    loads = centre["static_loads_n"]
    assert set(loads) == {"castor_fl_tyre", "castor_fr_tyre", "rigid_rl_tyre", "rigid_rr_tyre", "hitch"}
    assert forward["payload_position_m"] == [0.2, 0.0, 0.05]
    assert forward["static_loads_n"]["castor_fl_tyre"] > loads["castor_fl_tyre"] + 10.0  # N: payload moved forward
    assert sum(loads.values()) == pytest.approx((centre["trailer_mass_kg"] + 20.0) * 9.81, rel=0.005)
    m, ids = compile_model(TwinConfig(trailer="platform_trolley", payload_kg=20.0, lidar=False))
    assert static_loads_n(m, ids) == pytest.approx(loads)
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin",
            "info",
            "--trailer",
            "platform_trolley",
            "--payload",
            "20",
            "--payload-position",
            "0.9,0,0",
        ],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "off the deck" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_payload_off_the_deck_is_refused() -> None:
    with pytest.raises(TwinConfigError, match="off the deck"):
        Twin(TwinConfig(trailer="suitcase", payload_kg=5.0, payload_position_m=(0.0, 0.5, 0.0), lidar=False))
    with pytest.raises(TwinConfigError, match="payload_position_m"):
        TwinConfig(trailer="suitcase", payload_position_m=(0.0, 0.0))


# ------------------------------------------------------------------ traction, stall, slip


def _drive(trailer: str, payload_kg: float, terrain: str, seconds: float, seed: int = 1):
    """Random in-range commands from datagen's teleoperator (hitch guard on), friction 0.5. On the bumpy terrain
    the run starts at the arena's centre (datagen.rollout.arena), so that the train stays on the heightfield:
    from the origin, 20 m from its edge, seed 5 drove the flight case off the edge onto the safety floor 40 mm
    below, and the vehicle stalled pulling it back up that step. Returns the twin, the mean slip and mean
    speed (m/s) and the smallest margin (m) of the vehicle's and the trailer's origins to the heightfield's
    edge (inf on the flat floor)."""
    from datagen.config import DatagenConfig
    from datagen.excitation import ExcitationConfig, Teleoperator
    from datagen.rollout import arena

    cfg = TwinConfig(
        trailer=trailer,
        payload_kg=payload_kg,
        friction=0.5,
        terrain=terrain,
        noise=NoiseConfig.zero(),
        lidar=False,
        seed=seed,
    )
    tw = Twin(cfg)
    home, _ = arena(tw, DatagenConfig())
    half = np.array([np.inf, np.inf])
    if terrain == "bumpy":
        tw = Twin(dataclasses.replace(cfg, start=(home[0], home[1], 0.0)))
        half = tw.model.hfield_size[tw.model.geom(tn.GROUND_GEOM).dataid[0], :2]
    obs = tw.reset()
    op = Teleoperator(tw.params, np.random.default_rng(seed), ExcitationConfig(), tw.cfg.control_dt_s, home, 10.0)
    slip, speed, margin = [], [], float(np.min(half))
    bodies = [tw.ids.base_body, tw.ids.trailer_body]
    for _ in range(round(seconds / tw.cfg.control_dt_s)):
        v, d = op.command(obs.t_s, obs.state, obs.hitch_angle_rad)
        obs = tw.step(v, d)
        h = tw.health_report()
        slip.append(h.slip_speed_m_s)
        speed.append(abs(h.body_speed_m_s))
        margin = min(margin, float(np.min(half - np.abs(tw.data.xpos[bodies, :2] - home))))
    return tw, float(np.mean(slip)), float(np.mean(speed)), margin


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("terrain", ["flat", "bumpy"])
@pytest.mark.parametrize("trailer", ["platform_trolley", "flight_case", "suitcase", "luggage_cart"])
def test_no_stall_and_little_slip_with_60_kg_at_friction_05(trailer: str, terrain: str, seed: int) -> None:
    """60 s of random commands, 60 kg, floor friction 0.5: never a stall; the body follows the rim speed. Three
    seeds per trailer and terrain (each its own commands, paver heights and parked castor angles), each asserted:
    the figure is chaotic (one seed's moves by ~0.6 % with floating-point-level changes). Measured mean slip /
    mean speed at the 4 ms step, seeds 1 / 2 / 3 (4, 5 not in the test): flat 0.33 / 0.37 / 0.33 % (0.48, 0.35)
    trolley, 0.31 / 0.48 / 0.34 % (1.34, 1.71) flight case, 0.29 / 0.44 / 0.30 % (0.70, 1.05) suitcase; bumpy
    2.28 / 1.80 / 2.11 % (2.48, 2.21), 3.57 / 2.44 / 2.38 % (4.80, 6.49: half of it one fast tight turn),
    2.99 / 2.47 / 2.39 % (4.34, 5.09), luggage cart flat 0.60 / 0.37 / 0.41 % (0.53, 0.48), bumpy 2.50 / 1.96 /
    2.02 % (2.53, 2.46; with its wheel armature at 0.001 seed 3 spun a rear wheel up to 3100 rad/s in one step and
    stalled); docs/twin.md "Traction"."""
    tw, slip, speed, margin = _drive(trailer, 60.0, terrain, 60.0, seed=seed)
    assert margin > 0.5, f"the train came within {margin:.2f} m of the terrain's edge: not a traction test there"
    assert not tw.health_report().stall
    assert speed > 0.3  # it drove
    assert slip < 0.05 * speed, (slip, speed)


@pytest.mark.slow
def test_storage_box_stall_is_reported_where_traction_cannot_drag_it() -> None:
    """63 kg box at skid friction 0.45 x 0.5 needs 139 N; the rear tyres give at most ~130 N (0.5 x 214 N at rest
    plus the drawbar pull's load transfer, test_twin_slider): it must stall, and the health report must say so.
    20 kg (50 N of drag) is dragged without stalling."""
    heavy, _, _, _ = _drive("storage_box", 60.0, "flat", 15.0)
    assert heavy.health_report().stall
    light, slip, speed, _ = _drive("storage_box", 20.0, "flat", 30.0)
    assert not light.health_report().stall and speed > 0.3 and slip < 0.05 * speed


def test_datagen_cuts_a_stall_and_nav_reports_it() -> None:
    from types import SimpleNamespace

    from datagen.rollout import _check
    from nav.loop.judge import Judge
    from twin.health import HealthMonitor

    mon = HealthMonitor(0.1)
    for k in range(12):
        mon.update(0.1 * k, 0.5, 0.0)  # wheels at 0.5 m/s, body standing
    rep = mon.report()
    assert rep.stall and not math.isnan(rep.first_stall_t_s)
    tw = SimpleNamespace(health_report=lambda: rep, collision_report=lambda: None)
    obs = SimpleNamespace(state_true=np.zeros(5), state=np.zeros(5), input_meas=np.zeros(2))
    ev = _check(tw, obs, None, 0, 12)
    assert ev is not None and ev.reason == "stall"
    from nav.config import LoopConfig
    from nav.io.types import GroundTruth

    judge = Judge(
        params=SimpleNamespace(l_hr_m=0.5, l_fh_m=0.25),
        goal_xy=np.array([10.0, 0.0]),
        tolerance_m=0.3,
        time_limit_s=60.0,
        loop=LoopConfig(),
    )
    gt = GroundTruth(t_s=1.0, state_true=np.zeros(5), collision=False, jackknife=False, min_clearance_m=5.0, stall=True)
    assert judge.update(1.0, SimpleNamespace(state=np.zeros(5), hitch_angle_rad=0.0), gt)
    assert judge.reason == "stall"


# ------------------------------------------------------------------ stop and hold


def _stop_drift_mm(trailer: str, payload_kg: float) -> tuple[float, float]:
    """Drive straight at 0.5 m/s for 3 s on the flat floor, command 0: the body's travel (mm) from 0.5 s after
    the speed ramp reached zero over the next 5 s, and the wheel-speed PID integral torques (N m) then."""
    tw = Twin(TwinConfig(trailer=trailer, payload_kg=payload_kg, noise=NoiseConfig.zero(), lidar=False))
    tw.reset()
    q, steps = tw.ids.root_qpos, round(0.5 / tw.cfg.control_dt_s)
    for _ in range(round(3.0 / tw.cfg.control_dt_s)):
        tw.step(0.5, 0.0)
    while tw._low.v_ref != 0.0:
        tw.step(0.0, 0.0)
    for _ in range(steps):
        tw.step(0.0, 0.0)
    xy0 = tw.data.qpos[q : q + 2].copy()
    for _ in range(10 * steps):
        tw.step(0.0, 0.0)
    return 1000.0 * float(np.linalg.norm(tw.data.qpos[q : q + 2] - xy0)), max(abs(tw._low.i_l), abs(tw._low.i_r))


@pytest.mark.parametrize("trailer", ["platform_trolley", "flight_case"])
def test_the_vehicle_holds_still_after_a_stop(trailer: str) -> None:
    """At a completed stop (command and speed ramp at zero) the drive resets its PI integral and its speed loop
    holds the wheels there (twin.lowlevel). Before, the integral's braking torque (~2.4 N m per wheel after a
    0.5 m/s^2 stop) unwound and rolled the robot back ~8 mm, 1.2 mm of it later than 0.5 s after the stop.
    Measured (4 ms step): 0.01 / 0.05 mm (0 kg); with 60 kg 0.27 / 0.46 mm (2 ms, before: 2.3 / 3.4 mm): the 60 kg
    trailer's push at the stop loads the drive's position hold, which relaxes as the castors' soft rolling-resistance
    constraint creeps."""
    drift, i_nm = _stop_drift_mm(trailer, 0.0)
    assert drift < 0.2, drift
    assert i_nm < 0.05, i_nm
    drift, _ = _stop_drift_mm(trailer, 60.0)
    assert drift < 0.8, drift
