"""``summary.png``: the picture ``nav run`` writes of every run (nav.recording.summary)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _params():
    from twin.params import system_params

    return system_params("platform_trolley", 10.0)


def test_the_towed_trailer_follows_the_plan_at_its_bar_length():
    from nav.recording.summary import towed_trailer_path

    p = _params()
    xs = np.linspace(0.0, 12.0, 241)
    straight = np.column_stack([xs, np.zeros_like(xs)])  # (K, 2): yaw from the path's direction
    tp = towed_trailer_path(straight, 0.6, p)  # starts swung out by 0.6 rad
    hitch = straight - np.array([p.l_fh_m, 0.0])
    assert np.allclose(np.hypot(*(hitch - tp).T), p.l_hr_m)  # always a bar's length behind the hitch
    assert abs(tp[0, 1]) > 0.4 * p.l_hr_m and abs(tp[-1, 1]) < 0.01  # pulled in line by the straight run
    with_yaw = towed_trailer_path(np.column_stack([straight, np.zeros(len(xs))]), 0.6, p)
    assert np.allclose(with_yaw, tp, atol=1e-9)


def test_a_run_through_run_scenario_writes_summary_png_and_names_it(tmp_path):
    from test_closed_loop_logic import KinematicIO, StandInStack, _scenario

    from nav.loop import run_scenario

    res = run_scenario(_scenario(), tmp_path, "unused", io=KinematicIO(), stack=StandInStack(), summary=True)
    png = tmp_path / "summary.png"
    assert res["outputs"]["summary"] == str(png) and "summary_error" not in res
    w, h = _png_size(png)
    assert (w, h) == (1200, 950)
    assert json.loads((tmp_path / "result.json").read_text())["outputs"]["summary"] == str(png)
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    # a later run without a picture removes the earlier run's (its result.json lists it) and says so
    res2 = run_scenario(_scenario(), tmp_path, "unused", io=KinematicIO(), stack=StandInStack())
    assert not png.exists() and res2["removed"] == [str(png)]


def test_a_picture_that_cannot_be_drawn_is_a_note_not_a_failed_run(tmp_path, monkeypatch):
    from test_closed_loop_logic import KinematicIO, StandInStack, _scenario

    import nav.recording.summary as summary
    from nav.loop import run_scenario

    def broken(*a, **k):
        raise RuntimeError("no fonts")

    monkeypatch.setattr(summary, "draw_summary", broken)
    res = run_scenario(_scenario(), tmp_path, "unused", io=KinematicIO(), stack=StandInStack(), summary=True)
    assert res["success"] and res["summary_error"] == "RuntimeError: no fonts" and "summary" not in res["outputs"]
    assert not (tmp_path / "summary.png").exists()


def test_draw_summary_shows_what_it_was_given(tmp_path):
    """The figure's content: the map's lines and the three time plots, from a collector built by hand."""
    from nav.io.types import Command, GroundTruth, Observation, PlanInfo
    from nav.recording.summary import SummaryCollector, draw_summary, summary_figure

    p = _params()
    col = SummaryCollector()
    for k in range(50):
        t = 0.1 * k
        s = np.array([0.08 * k, 0.0, 0.0, 0.0, 0.0])
        col.observation(Observation(t, s, np.array([0.8, 0.01]), 0.02, 0.0, 0.0))
        col.command(Command(t, 0.8, 0.01))
        mv = np.array([[3.0, -2.0 + 0.1 * k, 0.3]])
        col.ground_truth(GroundTruth(t, s, False, False, 1.0, moving_obstacles=mv))
        if k in (0, 20):
            ref = np.column_stack([np.linspace(0.08 * k, 6.0, 30), np.zeros(30)])
            col.plan(PlanInfo(t, np.zeros((0, 3)), ref, np.zeros((31, 5)), np.zeros(30), 0.0, 0.0, 1.0))
    col.plan(PlanInfo(5.0, np.zeros((0, 3)), ref, np.zeros((31, 5)), np.zeros(30), 0.0, 0.0, 1.0))  # same plan
    assert len(col.plans) == 2 and len(col.walkers) == 50
    scene = {
        "start": {"x": 0.0, "y": 0.0, "yaw": 0.0},
        "goal": {"x": 5.0, "y": 0.0, "yaw": 0.0, "tolerance_m": 0.5},
        "obstacles": [{"type": "circle", "x": 2.0, "y": 1.5, "r": 0.4}],
        "dynamic": [{"r": 0.3, "waypoints": [[3.0, -2.0], [3.0, 3.0]]}],
    }
    result = {"scenario": "hand", "success": True, "time_s": 4.9, "goal_error_m": 0.2}
    fig = summary_figure(col, p, {"scene": scene}, result)
    mp, hitch, speed, steer = fig.axes
    assert mp.get_title().startswith("hand: SUCCESS - platform_trolley")
    labels = {ln.get_label(): ln for ln in mp.get_lines()}
    assert {"planned, vehicle (2 plans)", "planned, trailer (towed along the plan)", "walker route"} <= set(labels)
    drove = labels["driven, vehicle rear axle (true)"].get_xydata()
    assert np.allclose(drove[:, 0], 0.08 * np.arange(50)) and np.allclose(drove[:, 1], 0.0)
    walker = labels["walker, true"].get_xydata()
    assert np.allclose(walker[[0, -1]], [[3.0, -2.0], [3.0, -2.0 + 4.9]])
    assert len(mp.patches) >= 1 + 1 + 2 * 7  # the obstacle, the goal circle, footprints at the snapshots
    assert hitch.get_title() == "hitch angle theta [deg]"
    assert np.allclose(hitch.get_lines()[0].get_ydata(), np.degrees(0.02))
    limits = [ln.get_ydata()[0] for ln in hitch.get_lines()[1:]]
    assert np.allclose(sorted(limits), [-np.degrees(p.hitch_limit_rad), np.degrees(p.hitch_limit_rad)])
    assert {ln.get_label() for ln in speed.get_lines()} == {"measured", "command"} and len(steer.get_lines()) == 2
    out = draw_summary(col, p, {"scene": scene}, result, tmp_path / "s.png")
    assert _png_size(out) == (1200, 950)
    with pytest.raises(ValueError, match="no robot state"):  # and nothing half-written
        draw_summary(SummaryCollector(), p, {}, {}, tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()
