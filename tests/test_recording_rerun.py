"""RerunRecorder and ``nav replay``: the .rrd holds the expected entity paths, read back with Rerun's
own API (``rerun.chunk.RrdReader(path).stream()``), plus a blueprint store; a replayed MCAP gives the
same entity paths as the live recording."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from rerun.chunk import RrdReader
from test_recording_synth import PARAMS, RUN_INFO, play, synthetic_run

from nav.io.types import GroundTruth
from nav.recording import McapRecorder, MultiRecorder
from nav.recording import rerun_recorder as RR
from nav.recording.replay import main as replay_main

N_STEPS = 30


def _read(path):
    reader = RrdReader(path)
    rows: dict[str, int] = defaultdict(int)
    timelines: dict[str, set[str]] = defaultdict(set)
    for chunk in reader.stream():
        rows.setdefault(chunk.entity_path, 0)
        if not chunk.is_static:  # static rows (series styles, the map mirror) are not samples
            rows[chunk.entity_path] += chunk.num_rows
        timelines[chunk.entity_path].update(chunk.timeline_names)
    return reader, rows, timelines


# The course of the synthetic run (what nav.recording.scene.scene_info makes of a scenario).
SCENE = {
    "start": {"x": 0.0, "y": 0.0, "yaw": 0.0},
    "goal": {"x": 6.0, "y": 1.0, "yaw": 0.0, "tolerance_m": 0.5},
    "obstacles": [
        {"type": "circle", "x": 3.0, "y": 1.0, "r": 0.3},
        {"type": "box", "x": -2.0, "y": 2.5, "yaw": 0.3, "length": 1.0, "width": 0.6},
    ],
    "dynamic": [{"r": 0.3, "waypoints": [[4.0, -3.0], [4.0, 3.0]]}],
}
SCENE_RUN_INFO = {**RUN_INFO, "scene": SCENE}


def walker_xy(t_s: float) -> tuple[float, float]:
    return 4.0, -3.0 + 0.5 * t_s


def with_truth(events):
    """After each observation, the twin's ground truth (true state, the walker where it is)."""
    out = []
    for kind, msg in events:
        out.append((kind, msg))
        if kind == "observation":
            out.append(
                (
                    "ground_truth",
                    GroundTruth(
                        t_s=msg.t_s,
                        state_true=msg.state,
                        collision=False,
                        jackknife=False,
                        min_clearance_m=1.0,
                        moving_obstacles=np.array([[*walker_xy(msg.t_s), 0.3]]),
                    ),
                )
            )
    return out


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    d = tmp_path_factory.mktemp("rrd")
    truth, events = synthetic_run(N_STEPS)
    events = with_truth(events)
    rec = MultiRecorder(
        [
            McapRecorder(d / "run.mcap", PARAMS, run_info=SCENE_RUN_INFO),
            RR.RerunRecorder(d / "run.rrd", PARAMS, run_info=SCENE_RUN_INFO),
        ]
    )
    play(events, rec)
    return d, events


def test_rrd_holds_the_expected_entity_paths(live):
    d, events = live
    reader, rows, timelines = _read(d / "run.rrd")
    assert [r.application_id for r in reader.recordings()] == [RR.APPLICATION_ID]
    # the layout made in code travels with the file: as the run started, and fitted to its data at close
    assert len(reader.blueprints()) == 2
    paths = {p.lstrip("/") for p in rows}
    missing = set(RR.ENTITY_PATHS) - paths
    assert not missing, missing
    n_obs = sum(1 for k, _ in events if k == "observation")
    n_cmd = sum(1 for k, _ in events if k == "command")
    n_plan = sum(1 for k, _ in events if k == "plan")
    assert rows[f"/{RR.YAW_MEASURED}"] == n_obs and rows[f"/{RR.VEHICLE}"] == n_obs
    assert rows[f"/{RR.TRAILER}"] == n_obs and rows[f"/{RR.LIDAR}"] == n_obs
    assert rows[f"/{RR.V_CMD}"] == n_cmd and rows[f"/{RR.DELTA_CMD}"] == n_cmd
    assert rows[f"/{RR.YAW_PREDICTED}"] == n_plan and rows[f"/{RR.OBSTACLES}"] == n_plan
    assert rows[f"/{RR.YAW_SE}"] == n_plan and rows[f"/{RR.HORIZON}"] == n_plan
    assert RR.TIMELINE in timelines[f"/{RR.YAW_MEASURED}"]
    assert RR.TIMELINE in timelines[f"/{RR.VEHICLE}"]


def test_rrd_values_are_the_run_values(live):
    d, events = live
    import pyarrow as pa

    reader = RrdReader(d / "run.rrd")
    vals = []
    for chunk in reader.stream():
        if chunk.entity_path == f"/{RR.YAW_MEASURED}" and not chunk.is_static:
            rb = chunk.to_record_batch()
            col = [c for c in rb.schema.names if c.endswith("Scalars:scalars")]
            assert col, rb.schema.names
            arr = rb.column(rb.schema.names.index(col[0]))
            vals += [float(np.asarray(v)[0]) for v in pa.array(arr).to_pylist()]
    want = [m.state[4] for k, m in events if k == "observation"]
    assert np.allclose(sorted(vals), sorted(want))


def test_rrd_appears_only_on_close(tmp_path):
    truth, events = synthetic_run(3)
    rec = RR.RerunRecorder(tmp_path / "run.rrd", PARAMS)
    for kind, msg in events:
        getattr(rec, kind)(msg)
    assert not (tmp_path / "run.rrd").exists()
    rec.close()
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]


def test_replay_of_the_mcap_gives_the_same_entity_paths(live, capsys):
    d, events = live
    rc = replay_main([str(d / "run.mcap"), "--out", str(d / "replayed.rrd")])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "replayed.rrd" in out.out
    _, live_rows, _ = _read(d / "run.rrd")
    _, rep_rows, _ = _read(d / "replayed.rrd")
    assert set(RR.ENTITY_PATHS) <= {p.lstrip("/") for p in rep_rows}
    for p in (RR.YAW_MEASURED, RR.V_CMD, RR.YAW_PREDICTED, RR.LIDAR, RR.OBSTACLES, RR.VEHICLE):
        assert rep_rows[f"/{p}"] == live_rows[f"/{p}"], p


def test_replay_refuses_a_broken_bag(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 50)
    rc = replay_main([str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "truncated" in err[0]
    assert not (tmp_path / "bad.rrd").exists()


def test_recording_doc_documents_every_entity_path():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "recording.md").read_text()
    for p in RR.ENTITY_PATHS:
        assert f"`{p}`" in doc, p


def _blueprint_columns(path) -> dict[str, list]:
    """Blueprint stores of a .rrd (the layout it started with, then the one fitted at close):
    ``{"<entity>|<column>": values}`` for every component column, the later store's value last."""
    reader = RrdReader(path)
    out: dict[str, list] = {}
    for chunk in (c for bp in reader.blueprints() for c in reader.stream(store=bp)):
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if ":" in name:
                out[f"{chunk.entity_path}|{name}"] = rb.column(rb.schema.names.index(name)).to_pylist()
    return out


def test_blueprint_frames_the_course_and_gives_each_signal_its_own_panel(live):
    d, _ = live
    cols = _blueprint_columns(d / "run.rrd")
    names = {v[0][0] for k, v in cols.items() if k.endswith("|ViewBlueprint:display_name")}
    for want in (
        "trailer yaw rate omega_zeta [rad/s]",
        "residual switch s_e (eq. 8), 0/1",
        "MPC solve time [ms]",
        "speed v [m/s]",
        "steering delta [rad]",
        "map legend",
    ):
        assert want in names, names
    assert any(n.startswith("hitch angle theta [rad]") for n in names) and any(n.startswith("map") for n in names)
    # the map view's bounds: the scene's extent plus the margin, y mirrored (map +y up), not square
    x0, x1, y0, y1 = RR.map_bounds(SCENE_RUN_INFO, PARAMS)
    bounds = [v[0][0] for k, v in cols.items() if k.endswith("|VisualBounds2D:range")]
    assert {"x_range": [x0, x1], "y_range": [-y1, -y0]} in bounds, bounds
    assert x0 < -2.0 - 0.5 and x1 > 6.0 + 0.5 and y0 < -3.3 and y1 > 3.3  # start, goal, box, walker path
    assert (x1 - x0) != pytest.approx(y1 - y0)
    # s_e on a fixed 0/1 axis, the hitch angle on the mechanical limit (each its own scale)
    ranges = sorted(tuple(v[0][0]) for k, v in cols.items() if k.endswith("|ScalarAxis:range"))
    assert (-0.1, 1.1) in ranges
    assert (pytest.approx(-1.05 * PARAMS.hitch_limit_rad), pytest.approx(1.05 * PARAMS.hitch_limit_rad)) in ranges


def test_rrd_holds_ground_truth_obstacles_goal_and_legend(live):
    d, events = live
    reader, rows, _ = _read(d / "run.rrd")
    static_rows: dict[str, int] = defaultdict(int)
    strips: dict[str, int] = {}
    for chunk in reader.stream():
        if chunk.is_static:
            static_rows[chunk.entity_path] += chunk.num_rows
            rb = chunk.to_record_batch()
            col = [c for c in rb.schema.names if c.endswith("LineStrips2D:strips")]
            if col:
                strips[chunk.entity_path] = len(rb.column(rb.schema.names.index(col[0])).to_pylist()[-1])
    # the scene's static obstacles, one outline each, as ground truth; goal and start markers
    assert strips[f"/{RR.TRUE_STATIC}"] == len(SCENE["obstacles"])
    assert static_rows[f"/{RR.GOAL}"] >= 1 and static_rows[f"/{RR.START}"] >= 1
    # the walker where the twin has it, once per tick (the ground-truth hook)
    n_truth = sum(1 for k, _ in events if k == "ground_truth")
    assert rows[f"/{RR.TRUE_MOVING}"] == n_truth > 0
    # a legend swatch for every map layer, in that layer's colour
    for key in RR.LAYER_STYLE:
        assert static_rows[f"/{RR.LEGEND}/{key}"] == 1 and static_rows[f"/{RR.LEGEND}/{key}/name"] == 1, key
    colours = [rgb for _, rgb in RR.LAYER_STYLE.values()]
    assert len(set(colours)) == len(colours)  # no two map layers share a colour


def test_a_recording_without_a_scene_still_has_the_layout(tmp_path):
    truth, events = synthetic_run(5)
    rec = RR.RerunRecorder(tmp_path / "run.rrd", PARAMS)  # no run_info: the map fits the data
    play(events, rec)
    cols = _blueprint_columns(tmp_path / "run.rrd")
    bounds = [v[0][0] for k, v in cols.items() if k.endswith("|VisualBounds2D:range")]
    legend = {"x_range": list(RR.legend_bounds()[0]), "y_range": list(RR.legend_bounds()[1])}
    assert bounds and all(b == legend for b in bounds)  # the legend's only (in each of the two layouts)
    _, rows, _ = _read(tmp_path / "run.rrd")
    assert f"/{RR.TRUE_STATIC}" not in rows and f"/{RR.VEHICLE}" in rows


def test_replay_until_renders_the_first_seconds_only(live, capsys):
    d, events = live
    assert replay_main([str(d / "run.mcap"), "--out", str(d / "first.rrd"), "--until", "1.0"]) == 0
    _, rows, _ = _read(d / "first.rrd")
    n_obs = sum(1 for k, m in events if k == "observation" and m.t_s <= 1.0 + 1e-9)
    assert rows[f"/{RR.YAW_MEASURED}"] == n_obs < sum(1 for k, _ in events if k == "observation")
    assert f"/{RR.TRUE_STATIC}" in rows  # the scene came from the bag's run info


@pytest.mark.parametrize(("lo", "hi"), [(-0.25, 0.35), (0.0, 1.05), (2.0, 12.0), (-0.4, 0.31), (-3.2, -2.9)])
@pytest.mark.parametrize("legend", [False, True])
def test_fitted_axis_ranges_cover_the_data_and_label_several_values(lo, hi, legend):
    """A panel's fitted y range holds the data, has >= 3 multiples of the power of ten the axis labels,
    and, for a panel with a legend, leaves room above the data for it."""
    import math

    r0, r1 = RR.fitted_range(lo, hi, legend)
    assert r0 <= lo and hi <= r1
    step = 10.0 ** math.floor(math.log10(hi - lo))
    labels = [k for k in range(math.ceil(r0 / step - 1e-9), math.floor(r1 / step + 1e-9) + 1)]
    assert len(labels) >= 3, (r0, r1, step)
    if legend:
        assert (r1 - hi) >= 0.25 * (hi - lo)
    assert RR.fitted_range(1.0, 1.0, legend)[0] < 1.0 < RR.fitted_range(1.0, 1.0, legend)[1]


def test_close_fits_the_panels_to_the_logged_data(tmp_path):
    truth, events = synthetic_run(10)
    rec = RR.RerunRecorder(tmp_path / "run.rrd", PARAMS)
    play(events, rec)
    limits = rec.fitted_limits()
    yaw = [m.state[4] for k, m in events if k == "observation"]
    lo, hi = limits["yaw_rate"]
    assert lo <= min(yaw) and max(yaw) <= hi and hi - lo < 2 * RR.axis_ranges(PARAMS)["yaw_rate"][1]
    speeds = [m.v_m_s for k, m in events if k == "command"]
    assert limits["speed"][0] <= min(speeds) and max(speeds) <= limits["speed"][1]
    reader = RrdReader(tmp_path / "run.rrd")
    assert reader.blueprints()  # the fitted layout is in the file


def test_walkers_have_their_own_colour_and_a_velocity_arrow(live):
    """The true walkers are drawn apart from the static obstacles, each with an arrow for its next
    second: the walker moves +0.5 m/s in y (walker_xy)."""
    import pyarrow as pa

    d, _ = live
    assert RR.LAYER_STYLE["walkers"][1] != RR.LAYER_STYLE["truth"][1]
    vectors = []
    for chunk in RrdReader(d / "run.rrd").stream():
        if chunk.entity_path == f"/{RR.TRUE_MOVING_VELOCITY}" and not chunk.is_static:
            rb = chunk.to_record_batch()
            col = [c for c in rb.schema.names if c.endswith("Arrows2D:vectors")]
            vectors += [v for row in pa.array(rb.column(rb.schema.names.index(col[0]))).to_pylist() for v in row]
    assert vectors
    assert np.allclose(np.asarray(vectors), [[0.0, 0.5]], atol=1e-6)
