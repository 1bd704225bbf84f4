"""Unit tests of experiments: courses, metrics, rolling predictions, report, plots, CLI.

Synthetic inputs only (no twin): a small kinematic vehicle-trailer stands in for the simulator
where a drive is needed, so these run in seconds. The real pipeline is exercised by
tests/test_experiments_reduced.py (slow).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from stand_ins import stand_in_params

from experiments import metrics as M
from experiments.config import EvalConfig, FigureEight, TurnCourse, reduced_config
from experiments.rolling import lambda_profile, predict_variants, variant_lambdas
from experiments.trajectories import figure_eight, min_turn_radius_m, turn_course_inputs
from twin.paper import PAPER_HORIZON
from twin.params import SystemParams
from twin.state import IDELTA, IOMEGA, IPSI, IV, IZETA, hitch_angle

REPO = Path(__file__).resolve().parents[1]


def synthetic_params(**kw) -> SystemParams:
    """A plausible parameter record for tests that must not depend on the MJCF."""
    base = dict(
        l_hr_m=0.8,
        trailer_mass_kg=12.0,
        total_mass_kg=55.6,
        vehicle_length_m=0.98,
        vehicle_width_m=0.74,
        vehicle_rear_overhang_m=0.2,
    )
    base.update(kw)
    return stand_in_params(**base)


# ----------------------------------------------------------------------------- courses
def test_turn_course_turns_the_vehicle_by_90_degrees_per_turn():
    p = synthetic_params()
    course = TurnCourse(turns=(1, 1, -1), straight_s=2.0, lead_in_s=2.0)
    u = turn_course_inputs(p, course, p.control_dt_s)
    yaw = np.cumsum(u[:, IV] * np.tan(u[:, IDELTA]) / p.wheelbase_m * p.control_dt_s)  # eq. 4 psi row
    assert yaw[-1] == pytest.approx(np.pi / 2.0, abs=0.06)  # +90 +90 -90
    assert yaw.max() == pytest.approx(np.pi, abs=0.08)
    assert np.all(np.abs(u[:, IDELTA]) <= p.max_steer_rad + 1e-12)
    assert np.all(u[:, IV] <= min(course.speed_m_s, p.max_speed_m_s) + 1e-12)
    # steering is ramped, never stepped
    assert np.max(np.abs(np.diff(u[:, IDELTA]))) <= 0.6 * p.control_dt_s + 1e-12


def test_turn_course_refuses_a_radius_the_vehicle_cannot_steer():
    p = synthetic_params()
    with pytest.raises(ValueError, match="max_steer_rad"):
        turn_course_inputs(p, TurnCourse(turn_radius_m=0.3), p.control_dt_s)


def test_figure_eight_is_time_indexed_at_the_reference_speed():
    eight = FigureEight(a_m=12.0, b_m=8.0, speed_m_s=0.5, laps=1.0)
    ref = figure_eight(eight, 0.1, ramp_s=2.0)
    step = np.hypot(*np.diff(ref[:, :2], axis=0).T)
    assert step[40:-2] == pytest.approx(0.05, rel=0.02)  # 0.5 m/s * 0.1 s after the ramp
    assert step[0] < 0.01  # starts from rest
    assert np.linalg.norm(ref[-1, :2] - ref[0, :2]) < 0.06  # closed loop back at the crossing
    assert ref[:, 0].max() == pytest.approx(12.0, abs=0.01) and ref[:, 0].min() == pytest.approx(-12.0, abs=0.01)
    # both lobes: the path turns left and right (heading derivative changes sign)
    turn = np.diff(ref[:, 2])
    assert (turn > 1e-3).any() and (turn < -1e-3).any()
    assert min_turn_radius_m(ref) == pytest.approx(2.99, abs=0.05)  # analytic minimum of this lemniscate


# ----------------------------------------------------------------------------- metrics
def test_rmse_per_step_and_nan_rows():
    pred = np.array([[1.0, 2.0], [3.0, np.nan]])
    truth = np.array([[0.0, 0.0], [0.0, 0.0]])
    r = M.rmse_per_step(pred, truth)
    assert r[0] == pytest.approx(np.sqrt((1 + 9) / 2))
    assert r[1] == pytest.approx(2.0)  # the NaN row is skipped
    with pytest.raises(ValueError):
        M.rmse_per_step(pred, truth[:, :1])


def test_future_windows_are_the_next_n_samples():
    s = np.arange(10.0)
    w = M.future_windows(s, np.array([0, 7]), 3)
    assert w[0].tolist() == [1.0, 2.0, 3.0]
    assert w[1, :2].tolist() == [8.0, 9.0] and np.isnan(w[1, 2])


def test_tracking_errors_are_distances_to_the_path():
    ref = np.stack([np.linspace(0, 10, 101), np.zeros(101)], axis=1)
    path = ref.copy()
    path[:, 1] = 0.1  # 0.1 m beside the path
    path[:, 0] -= 0.3  # lag along the path does not count
    path[50:, 1] = -0.3
    e = M.tracking_errors(path[5:], ref)
    d = np.r_[np.full(45, 0.1), np.full(51, 0.3)]
    assert e["mean_m"] == pytest.approx(d.mean()) and e["std_m"] == pytest.approx(d.std())
    assert e["max_m"] == pytest.approx(0.3)
    assert M.distance_to_polyline(np.array([[5.0, 2.0], [12.0, 0.0]]), ref) == pytest.approx([2.0, 2.0])


def test_crossing_and_domination():
    a = np.array([0.1, 0.2, 0.5, 0.6])
    b = np.array([0.3, 0.3, 0.4, 0.7])
    assert M.first_crossing(a, b) == 3
    assert M.first_crossing(a, b + 1.0) is None
    ok, bad = M.dominates(a, b)
    assert not ok and bad == [3]


# ----------------------------------------------------------------------------- rolling (eq. 7d, 8)
def test_lambda_profile_is_eq8():
    lam = lambda_profile(1, 15, 30)
    assert lam[0] == 1.0 and lam[5] == pytest.approx(1 - 5 / 15) and np.all(lam[15:] == 0.0)
    assert np.all(lambda_profile(0, 15, 30) == 0.0)
    assert np.all(lambda_profile(0, None, 30) == 1.0)  # unweighted ignores s_e


def _model(n_f: int = 3):
    import torch

    from training.model import NominalModel

    torch.manual_seed(0)
    m = NominalModel(n_f=n_f, dt_s=0.1, wheelbase_m=0.55, out_std=0.05)
    m.eval()
    return m


def test_predict_variants_adds_lambda_weighted_residual():
    m = _model()
    rng = np.random.default_rng(0)
    hist = np.column_stack([rng.normal(0, 0.2, 4), rng.normal(0, 0.1, 4), np.full(4, 0.6), np.full(4, 0.2)])
    fut = np.tile([0.6, 0.2], (29, 1))
    c = 0.05
    names, lam = variant_lambdas(1, 30, (15,))
    om = predict_variants(m, hist, fut, lambda z: np.full(z.shape[0], c), lam)
    nom, unw, wei = om
    assert names == ["nominal", "unweighted", "weighted_nc15"]
    assert unw[0] - nom[0] == pytest.approx(c)  # one step: f + 1 * e
    assert wei[0] - nom[0] == pytest.approx(c)  # lambda_e(0) = 1
    assert not np.allclose(unw, wei)  # they separate once lambda decays
    om0 = predict_variants(m, hist, fut, None, lam)
    assert np.allclose(om0, om0[0]) and np.allclose(om0[0], nom)


# ----------------------------------------------------------------------------- generalization logic
class _KinematicTwin:
    """Vehicle-trailer with towed-point kinematics, omega_{k+1} = v_k sin(theta_k) / L (no MuJoCo)."""

    def __init__(self, params):
        self.params = params
        self.x = np.zeros(5)

    def _obs(self):
        class _Obs:
            pass

        o = _Obs()
        o.state = self.x.copy()
        o.state_true = self.x.copy()
        return o

    def reset(self):
        self.x = np.zeros(5)
        return self._obs()

    def step(self, v, delta):
        p = self.params
        x = self.x.copy()
        theta = hitch_angle(x)
        x[0] += v * np.cos(x[IPSI]) * p.control_dt_s
        x[1] += v * np.sin(x[IPSI]) * p.control_dt_s
        x[IPSI] += v * np.tan(delta) / p.wheelbase_m * p.control_dt_s
        x[IZETA] += self.x[IOMEGA] * p.control_dt_s
        x[IOMEGA] = v * np.sin(theta) / (p.l_fh_m + p.l_hr_m)
        self.x = x
        return self._obs()


class _KinematicIO:
    """The kinematic plant behind the nav.io RobotIO surface the experiment drives (reset/send/ground_truth)."""

    def __init__(self, params):
        self.twin = _KinematicTwin(params)
        self.params = params
        self.t_s = 0.0
        self.closed = False

    def _obs(self, o):
        class Obs:  # noqa: N801
            pass

        out = Obs()
        out.t_s, out.state = self.t_s, o.state
        return out

    def reset(self):
        self.t_s = 0.0
        return self._obs(self.twin.reset())

    def send(self, cmd):
        self.t_s += self.params.control_dt_s
        return self._obs(self.twin.step(cmd.v_m_s, cmd.delta_rad))

    def ground_truth(self):
        class GT:  # noqa: N801
            pass

        gt = GT()
        gt.state_true = self.twin.x.copy()
        return gt

    def close(self):
        self.closed = True


def test_generalization_scores_three_models_and_residual_learns(monkeypatch):
    import torch

    from experiments import generalization as G
    from experiments.config import CONDITIONS
    from training.model import NominalModel

    torch.manual_seed(0)
    # nominal = "omega stays as it is" (increment model with a zero output layer): wrong in turns
    model = NominalModel(n_f=3, dt_s=0.1, wheelbase_m=0.55, out_std=0.05)
    with torch.no_grad():
        model.mlp.layers[-1].weight.zero_()
        model.mlp.layers[-1].bias.zero_()
    model.eval()
    p = synthetic_params()
    cfg = EvalConfig(course=TurnCourse(turns=(1, -1), straight_s=3.0, lead_in_s=3.0, speed_m_s=0.6), score_from_tick=60)
    ios = []
    run = G.run_condition(CONDITIONS[0], model, cfg, io_factory=lambda c: ios.append(_KinematicIO(p)) or ios[-1])
    assert ios[0].closed
    # the warm-up ticks are driven and learned from, not scored; the full-course numbers are kept
    assert run.details.windows == run.details.ticks - cfg.horizon_n + 1 - 60
    assert set(run.details.rmse_full_course_k1_kN) == {"nominal", "unweighted", "weighted", "adaptive"}
    with pytest.raises(ValueError, match="score_from_tick"):
        G.run_condition(
            CONDITIONS[0], model, dataclasses.replace(cfg, score_from_tick=10_000), io_factory=lambda c: _KinematicIO(p)
        )
    for k in ("nominal", "unweighted", "weighted", "adaptive", "weighted_nc5", "weighted_nc30"):
        assert len(run.rmse[k]) == 30 and np.all(np.isfinite(run.rmse[k]))
    assert run.details.s_e_fraction > 0.1  # the switch did turn the residual on
    # the residual learned the error (0.84 here: the averaged residual lags the iterate by ~20 ticks)
    assert run.rmse["unweighted"][0] < 0.9 * run.rmse["nominal"][0]
    assert run.rmse["weighted"][0] < run.rmse["nominal"][0]
    # the adaptive weighting (tracked beside eq. 8 from the same residual) is never much worse than
    # the better of f and f + e here
    best = np.minimum(run.rmse["nominal"], run.rmse["unweighted"])
    assert np.all(np.asarray(run.rmse["adaptive"]) <= 1.1 * best)
    # the bootstrap noise of the curve differences is there, finite and positive
    nz = run.details.noise
    for pair in ("weighted_minus_nominal", "unweighted_minus_nominal", "adaptive_minus_best"):
        assert len(nz[pair]["diff"]) == 30 and np.all(np.asarray(nz[pair]["sd"]) > 0)
    s = run.curves().to_json()
    assert set(s) == {"nominal", "unweighted", "weighted", "adaptive"}
    assert set(run.details.to_json()) >= {"ticks", "noise", "rmse_vs_true_k1_kN"}


def test_generalization_residual_sees_only_the_past_in_navigation_order():
    """At tick k the residual that predicts has learned on frames 0..k-1 (update before observe, as
    nav.loop does), s_e of that tick is recorded, and no state after x_k reaches it."""
    from experiments import generalization as G

    class Spy:
        def __init__(self):
            self.frames, self.log, self.s_e = [], [], 0

        def observe(self, x, u):
            self.frames.append(np.array(x))

        def update(self):
            self.s_e = len(self.frames) % 2  # a switch that depends on what was seen
            self.log.append(("update", len(self.frames)))

        def e_omega_numpy(self, z):
            self.log.append(("predict", len(self.frames)))
            return np.zeros(np.atleast_2d(z).shape[0])

    rng = np.random.default_rng(0)
    n = 60
    drive = G.Drive(
        states=rng.normal(0, 0.1, (n + 1, 5)),
        truth=np.full((n + 1, 5), np.nan),
        inputs=np.tile([0.5, 0.1], (n, 1)),
        dt_s=0.1,
    )
    cfg = EvalConfig(horizon=PAPER_HORIZON.replace(N=10, n_c=5), n_c_ablation=(5,))
    spy = Spy()
    preds, starts, s_e, _ = G.score_drive(_model(), drive, spy, cfg)
    assert starts[0] == 3 and starts[-1] == n - 10
    seen = [c for kind, c in spy.log if kind == "predict"]
    assert sorted(set(seen)) == list(starts)  # predictions from tick k made with frames 0..k-1 observed
    ups = [c for kind, c in spy.log if kind == "update"]
    assert ups == list(range(n))  # update at tick k sees frames 0..k-1 only
    assert np.array_equal(s_e, np.arange(n) % 2)
    np.testing.assert_array_equal(spy.frames[-1], drive.states[n - 1])  # x_T never observed before the end
    assert np.all(np.isfinite(preds["nominal"][starts])) and np.all(np.isnan(preds["nominal"][: starts[0]]))


# ----------------------------------------------------------------------------- report and plots
def _synthetic_metrics(weighted_worse: bool = False) -> dict:
    k = np.arange(1, 31)
    nom = 0.02 + 0.002 * k
    unw = 0.01 + 0.004 * k
    wei = np.minimum(nom, unw) + (0.01 * (k == 20) if weighted_worse else 0.0)
    gen = {
        c: {"nominal": nom.tolist(), "unweighted": unw.tolist(), "weighted": wei.tolist()}
        for c in ("trolley_light", "storage_box")
    }
    return {
        "generalization": gen,
        "tracking": {
            "platform_trolley": {
                "nominal": {"mean_m": 0.12, "std_m": 0.05, "max_m": 0.3},
                "weighted": {"mean_m": 0.05, "std_m": 0.04, "max_m": 0.2},
            }
        },
        "transport": [
            {
                "scenario": "leg1",
                "trailer": "suitcase",
                "payload_kg": 5.0,
                "success": True,
                "collision": False,
                "jackknife": False,
                "min_clearance_m": 0.4,
                "time_s": 70.0,
                "goal_error_m": 0.3,
                "path_length_m": 50.0,
                "mpc_ms": {"median": 8.0, "p99": 14.0, "max": 20.0},
                "residual_active_fraction": 0.2,
            }
        ],
        "ablations": {
            "n_c": {
                "storage_box": {"5": wei.tolist(), "15": wei.tolist(), "30": wei.tolist(), "unweighted": unw.tolist()}
            }
        },
    }


def test_report_puts_paper_numbers_beside_ours_and_flags_differences(tmp_path):
    from experiments.report import generalization_checks, write_report

    m = _synthetic_metrics()
    path = write_report(m, tmp_path, 15, {"model": "models/nominal", "wall_s": 12.0})
    text = path.read_text()
    assert "0.16" in text and "0.06" in text and "0.22" in text  # paper Table I
    assert "1/1" in text  # transport tally
    assert "weighted <= nominal at every horizon in every condition" in text
    c = generalization_checks(m["generalization"], 15)["storage_box"]
    assert (
        c.weighted_le_nominal and c.unweighted_beats_nominal_step1 and c.crossover_step == 5
    )  # 0.01 + 0.004 k = 0.02 + 0.002 k at k = 5
    text_bad = write_report(_synthetic_metrics(weighted_worse=True), tmp_path, 15, {}).read_text()
    assert "weighted is worse than nominal at steps 20 " in text_bad
    assert "'never worse' does not hold" in text_bad
    assert "in storage_box it comes earlier" in text_bad  # crossover at 5, far from n_c = 15: said so
    assert "Transport: all 1 legs delivered" in text_bad


def test_plots_write_png_files(tmp_path):
    from experiments import plots

    m = _synthetic_metrics()
    files = [
        plots.plot_generalization(m["generalization"]["trolley_light"], "x", tmp_path / "g.png"),
        plots.plot_generalization_grid(m["generalization"], {}, tmp_path / "grid.png"),
        plots.plot_tracking(
            np.c_[np.sin(np.linspace(0, 6, 50)), np.zeros(50)], {"nominal": np.zeros((10, 2))}, "t", tmp_path / "t.png"
        ),
        plots.plot_omega_prediction(
            np.arange(20) * 0.1, np.zeros(20), np.ones(20), (np.arange(20) % 7) < 3, "o", tmp_path / "o.png"
        ),
        plots.plot_controls(np.arange(20) * 0.1, np.ones(20), np.zeros(20), "c", tmp_path / "c.png"),
    ]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp.png"))


def test_series_recorder_aligns_one_step_predictions():
    from experiments.transport import SeriesRecorder

    class Obs:
        def __init__(self, t, w):
            self.t_s, self.state = t, np.array([0, 0, 0, 0, w])

    class Plan:
        def __init__(self, t, w, s):
            self.t_s, self.omega_pred, self.s_e = t, np.array([w, 9.0]), s

    class Cmd:
        def __init__(self, t):
            self.t_s, self.v_m_s, self.delta_rad = t, 0.5, 0.1

    r = SeriesRecorder()
    for k in range(5):
        r.observation(Obs(0.1 * k, float(k)))
        if k < 4:
            r.plan(Plan(0.1 * k, float(k) + 1.1, k % 2))
            r.command(Cmd(0.1 * k))
    a = r.arrays(0.1)
    assert np.isnan(a["omega_pred"][0])
    assert a["omega_pred"][1:].tolist() == pytest.approx([1.1, 2.1, 3.1, 4.1])  # predicted for t + dt
    assert a["s_e"].tolist() == [0, 0, 1, 0, 1]
    assert a["v_m_s"].shape == (4,)


# ----------------------------------------------------------------------------- config and CLI
def test_reduced_config_is_short_and_small():
    r = reduced_config()
    assert r.reduced and len(r.conditions) == 2 and not r.ablations
    assert len(r.course.turns) < len(EvalConfig().course.turns)
    assert set(r.conditions) <= set(EvalConfig().conditions)


def test_cli_bad_model_dir_fails_with_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "reports"
    p = subprocess.run(
        [sys.executable, "-m", "experiments", "--model", str(tmp_path / "nope"), "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode != 0
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]
    assert not out.exists()


def test_cli_bad_section_is_refused(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "experiments", "--model", "x", "--out", str(tmp_path / "r"), "--only", "tracking,bogus"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "bogus" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_metrics_json_is_strict(tmp_path):
    from ttutil.atomic import write_json_atomic

    write_json_atomic(tmp_path / "m.json", {"a": np.float64("nan"), "b": np.arange(3), "c": np.bool_(True)})
    assert json.loads((tmp_path / "m.json").read_text()) == {"a": None, "b": [0, 1, 2], "c": True}


def test_ablations_reuse_the_training_runs_stored_in_the_checkpoint(tmp_path):
    from experiments.ablations import from_checkpoint
    from training.checkpoint import save_nominal

    m = _model()
    r_main, r_single, r_nf0 = [0.05] * 30, [0.06] * 30, [0.07] * 30
    info = {
        "training": {"config": {"loss": "rolling", "n_f": 3}},
        "metrics": {
            "test": {"rmse_omega": r_main, "windows": 100},
            "ablations": {
                "loss_single": {"loss": "single", "n_f": 3, "rmse_omega": r_single},
                "n_f_0": {"loss": "rolling", "n_f": 0, "rmse_omega": r_nf0},
            },
        },
    }
    save_nominal(m, tmp_path / "ck", info)
    ab = from_checkpoint(tmp_path / "ck")
    assert ab["loss"]["rolling_nf3"]["rmse_omega"] == r_main and ab["loss"]["single_nf3"]["rmse_omega"] == r_single
    assert ab["history"]["rolling_nf0"]["rmse_omega"] == r_nf0
    save_nominal(m, tmp_path / "bare")
    assert from_checkpoint(tmp_path / "bare") is None  # a placeholder: the ablation models get trained instead


# ----------------------------------------------------------------------------- tracking loop logic
class _PathIO:
    """Fake RobotIO: the trailer point advances along the given path by v * dt per command (or not at all)."""

    def __init__(self, params, ref, move: bool):
        from twin.geometry import vehicle_pose_from_trailer_pose

        self.params, self.ref, self.move, self.s = params, ref, move, 0.0
        self._pose = lambda p: vehicle_pose_from_trailer_pose(p, params)
        self.arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(ref[:, :2], axis=0).T))]

    def _state(self):
        p = np.array([np.interp(self.s, self.arc, self.ref[:, k]) for k in range(3)])
        x = np.zeros(5)
        x[[0, 1, 2]] = self._pose(p)
        x[3] = p[2]
        return x

    def _obs(self):
        from nav.io.types import Observation

        return Observation(
            t_s=0.0,
            state=self._state(),
            input_meas=np.zeros(2),
            hitch_angle_rad=0.0,
            imu_yaw_rad=0.0,
            imu_yaw_rate_rad_s=0.0,
        )

    def reset(self):
        return self._obs()

    def send(self, cmd):
        if self.move:
            self.s += cmd.v_m_s * self.params.control_dt_s
        return self._obs()

    def ground_truth(self):
        from nav.io.types import GroundTruth

        return GroundTruth(
            t_s=0.0, state_true=self._state(), collision=False, jackknife=False, min_clearance_m=9.0, contacts=()
        )


class _ConstMPC:
    def __init__(self, v):
        self.v, self.refs = v, []

    def solve(self, x_hist, u_hist, ref_xy, x_ter, obstacles, **kw):
        self.refs.append(np.asarray(ref_xy))

        class S:
            ok, u0 = True, np.array([self.v, 0.0])

        return S()


@pytest.mark.parametrize("move", [True, False])
def test_tracking_loop_finishes_the_lap_or_reports_a_stall(move, monkeypatch):
    import experiments.tracking as T
    from experiments.trajectories import figure_eight

    cfg = reduced_config(eight=FigureEight(laps=0.15, speed_m_s=0.6))
    p = synthetic_params(trailer="platform_trolley")
    monkeypatch.setattr("experiments.tracking.system_params", lambda trailer, payload_kg=0.0: p)
    ref = figure_eight(cfg.eight, p.control_dt_s)
    mpc = _ConstMPC(0.6)
    run = T.run_tracking(
        "platform_trolley",
        "nominal",
        _model(),
        cfg,
        io_factory=lambda c: _PathIO(p, ref, move),
        mpc_factory=lambda *a: mpc,
    )
    # tracking mode: trailer reference x, y and the path heading (the MPC's trailer-yaw term)
    assert mpc.refs[0].shape == (31, 3)
    seg = np.diff(mpc.refs[0][:, :2], axis=0)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    assert np.max(np.abs(np.angle(np.exp(1j * (mpc.refs[0][:-1, 2] - heading))))) < 0.1
    if move:  # perfect follower: finishes in about the nominal lap time, ~zero error
        assert run.details.completed and not run.details.stalled
        assert run.errors.max_m < 0.02
        assert abs(run.details.lap_time_s - run.details.lap_time_nominal_s) < 3.0
        # the reference starts at the trailer's projection and runs ahead at 0.6 m/s * 0.1 s
        assert np.hypot(*np.diff(mpc.refs[50][:, :2], axis=0).T) == pytest.approx(0.06, abs=0.005)
    else:  # a trailer that never moves is a stall, not a perfect score
        assert not run.details.completed and run.details.stalled
        assert run.details.lap_time_s == pytest.approx(15.0, abs=0.5)


def test_report_says_which_model_is_implicated_when_a_lap_is_not_finished(tmp_path):
    from experiments.report import discussion

    m = _synthetic_metrics()
    m["tracking"]["flight_case"] = {
        "nominal": {"mean_m": 0.1, "std_m": 0.1, "max_m": 0.3},
        "weighted": {"mean_m": 0.5, "std_m": 0.1, "max_m": 1.0},
    }
    det = {
        "flight_case/nominal": {"completed": True},
        "flight_case/weighted": {"completed": False, "stalled": True, "progress_fraction": 0.3},
    }
    m["meta"] = {"details": {"tracking": det}}
    text = "\n".join(discussion(m, 15))
    assert "flight_case, weighted: the lap was NOT finished (stalled after 30 %" in text
    assert "with the nominal model finished the lap" in text
    assert "flight_case: no Table I comparison" in text
    det["flight_case/nominal"] = {"completed": False, "stalled": True, "progress_fraction": 0.6}
    assert "Both models fail on this trailer" in "\n".join(discussion(m, 15))


def test_block_bootstrap_is_paired_and_deterministic():
    from experiments.metrics import block_bootstrap_rmse

    rng = np.random.default_rng(0)
    a = rng.normal(0.0, 1.0, (400, 3)) ** 2
    b = 1.21 * a  # the same windows, 10 % worse RMSE everywhere
    boot = block_bootstrap_rmse({"a": a, "b": b}, 20, 200, seed=1)
    again = block_bootstrap_rmse({"a": a, "b": b}, 20, 200, seed=1)
    np.testing.assert_array_equal(boot["a"], again["a"])
    # paired: the ratio is exactly 1.1 in every replicate, so the difference's spread is that of 0.1 RMSE
    np.testing.assert_allclose(boot["b"] / boot["a"], 1.1, rtol=1e-12)
    sd = np.std(boot["a"], axis=0)
    assert np.all(sd > 0.01) and np.all(sd < 0.2)  # RMSE of 400 chi2 draws: sd ~ 0.05


def test_turn_patches_cover_every_turn_of_the_course():
    from experiments.config import TurnCourse
    from experiments.trajectories import turn_course_inputs, turn_patches

    p = synthetic_params()
    course = TurnCourse(turns=(1, -1, 1), straight_s=3.0, lead_in_s=2.0)
    u = turn_course_inputs(p, course, 0.1)
    patches = turn_patches(u, p, 0.1, (0.0, 0.0, 0.0), 0.25)
    assert len(patches) == 3 and all(pt.friction == 0.25 for pt in patches)
    with pytest.raises(Exception):  # noqa: B017 - TwinConfig rejects a bad patch
        from twin.config import TwinConfig

        TwinConfig(friction_patches=turn_patches(u, p, 0.1, (0.0, 0.0, 0.0), 0.0))


def test_must_show_uses_the_bootstrap_noise():
    from experiments.report import must_show_generalization

    n = 30
    nom = np.linspace(0.05, 0.2, n)
    gen = {
        "c": {
            "nominal": nom.tolist(),
            "unweighted": (0.8 * nom).tolist(),
            "weighted": (nom + 0.001).tolist(),
            "adaptive": (0.81 * nom).tolist(),
        }
    }
    sd = np.full(n, 0.002)
    details = {
        "c": {
            "noise": {
                "weighted_minus_nominal": {"diff": [0.001] * n, "sd": sd.tolist()},
                "unweighted_minus_nominal": {"diff": (-0.2 * nom).tolist(), "sd": sd.tolist()},
                "adaptive_minus_best": {"diff": (0.01 * nom).tolist(), "sd": sd.tolist()},
            }
        }
    }
    r = must_show_generalization(gen, details)["c"]
    assert r.weighted_le_nominal_noise and r.adaptive_le_105 and r.fe_beats_f_k1_5
    assert r.adaptive_ratio_max == pytest.approx(0.81 / 0.8)
    details["c"]["noise"]["weighted_minus_nominal"]["diff"] = [0.005] * n  # 2.5 sd worse
    assert not must_show_generalization(gen, details)["c"].weighted_le_nominal_noise


def test_conditions_twin_configs_and_unavailable_ones():
    """Every condition's twin config carries its placement / patches / pushes and the error sources;
    a trailer or field this twin lacks is ConditionUnavailable (reported, not a failure)."""
    from experiments.config import CONDITIONS
    from experiments.generalization import ConditionUnavailable, condition_twin_config
    from twin import TRAILERS
    from twin.params import system_params

    cfg = EvalConfig()
    by = {c.name: c for c in CONDITIONS}
    assert len([c for c in CONDITIONS if c.paper]) == 6 and len(CONDITIONS) >= 10
    for name in ("low_friction_turns", "pushes"):
        c = by[name]
        p = system_params(c.trailer, c.payload_kg)
        from experiments.trajectories import turn_course_inputs

        tc = condition_twin_config(c, cfg, p, turn_course_inputs(p, cfg.course, p.control_dt_s))
        assert tc.errors == cfg.errors and tc.errors.enabled
        if name == "pushes":
            assert tc.push.rate_hz > 0
        else:
            assert len(tc.friction_patches) == len(cfg.course.turns)
    if "luggage_cart" not in TRAILERS:
        with pytest.raises(ConditionUnavailable, match="luggage_cart"):
            condition_twin_config(by["luggage_cart"], cfg)


def test_regression_courses_are_globbed_and_reported():
    from experiments.config import reduced_config
    from experiments.report import write_report
    from experiments.transport import regression_paths

    repo = Path(__file__).resolve().parents[1]
    assert regression_paths(reduced_config()) == []  # the reduced run skips them
    found = regression_paths(EvalConfig(regression_glob=str(repo / "scenarios" / "ci_*.toml")))
    assert found and found == sorted(found)
    metrics = {
        "regression": [
            {
                "scenario": "nav_x",
                "trailer": "t",
                "payload_kg": 1.0,
                "success": True,
                "collision": False,
                "jackknife": False,
                "min_clearance_m": 0.5,
                "time_s": 10.0,
            },
            {"scenario": "nav_y", "error": "RuntimeError: boom"},
        ]
    }
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        text = write_report(metrics, Path(d), 15, {}).read_text()
    assert "Delivered without collision or jackknife: **1/2**" in text and "RuntimeError: boom" in text


def test_payload_sensitivity_table_has_before_and_now_and_the_cli_refuses_bad_trailers(tmp_path):
    from twin.sensitivity import BEFORE, markdown_table

    now = {
        "flight_case": {"rms_hitch_deg": 3.351, "rms_yaw_rate_rad_s": 0.0251, "max_abs_hitch_heavy_deg": 40.0},
        "luggage_cart": {"rms_hitch_deg": 1.0, "rms_yaw_rate_rad_s": 0.01, "max_abs_hitch_heavy_deg": 20.0},
    }
    lines = markdown_table(now).splitlines()
    assert len(lines) == 4 and "before" in lines[0]
    assert lines[2].startswith(f"| flight_case | {BEFORE['flight_case']['rms_hitch_deg']:.2f} deg | 3.35 deg |")
    assert "| luggage_cart | n/a | 1.00 deg |" in lines[3]  # no record of the old physics for it
    assert "n/a" in markdown_table(now, 80.0, 10.0).splitlines()[2]  # 'before' was 60 vs 10 kg only
    p = subprocess.run(
        [sys.executable, "-m", "twin.sensitivity", "--trailers", "wheelbarrow", "--md", str(tmp_path / "t.md")],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert p.returncode == 2 and "wheelbarrow" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "t.md").exists()


def test_gap_effect_variants_switch_one_mechanism_off_each():
    """The gap ablation has one variant per mechanism the profile switches on and the trailer has, each with only
    that one off; the evaluation twins (tracking, generalization) carry the profile."""
    from experiments.ablations import gap_effect_variants
    from experiments.config import CONDITIONS
    from experiments.generalization import condition_twin_config
    from twin import gap as G

    cfg = EvalConfig()
    assert cfg.gap == G.load("typical") and not cfg.gap.is_none
    variants = dict(gap_effect_variants(cfg, "platform_trolley"))
    assert list(variants) == list(G.EFFECTS)  # typical switches every mechanism on, the trolley has every part
    # the flight case has four castors and no rigid wheel: no toe to switch off
    assert [e for e, _ in gap_effect_variants(cfg, "flight_case")] == [e for e in G.EFFECTS if e != "rigid_toe"]
    for name, v in variants.items():
        changed = {f for f in G.EFFECTS[name] if getattr(v.gap, f) != getattr(cfg.gap, f)}
        assert changed and all(getattr(v.gap, f) == off for f, off in G.EFFECTS[name].items())
        others = {k: x for e, fs in G.EFFECTS.items() if e != name for k, x in fs.items()}
        assert all(getattr(v.gap, f) == getattr(cfg.gap, f) for f in others)
        assert G.active_effects(v.gap) == [e for e in G.EFFECTS if e != name]
    assert gap_effect_variants(dataclasses.replace(cfg, gap=G.GapConfig()), "flight_case") == []
    assert condition_twin_config(CONDITIONS[0], cfg).gap == cfg.gap


def test_report_puts_the_gap_free_run_and_each_gap_effect_beside_the_gap_run(tmp_path):
    """Table I gap / gap-free / paper with each model's gain over nominal, and each mechanism's share of the
    gap's added error = (all on - that one off) / (all on - gap-free)."""
    from experiments.report import write_report

    m = _synthetic_metrics()
    gap_free_tr = {
        "platform_trolley": {
            "nominal": {"mean_m": 0.02, "std_m": 0.01, "max_m": 0.05},
            "weighted": {"mean_m": 0.018, "std_m": 0.01, "max_m": 0.05},
        }
    }
    m["tracking"] = {
        "platform_trolley": {
            "nominal": {"mean_m": 0.05, "std_m": 0.02, "max_m": 0.1},
            "weighted": {"mean_m": 0.03, "std_m": 0.02, "max_m": 0.08},
        }
    }
    m["gap_free"] = {"generalization": m["generalization"], "tracking": gap_free_tr}
    run = lambda mean: {"mean_m": mean, "std_m": 0.01, "max_m": 0.1, "completed": True}  # noqa: E731
    m["ablations"]["gap_effects"] = {
        "platform_trolley/nominal": {"all_on": run(0.05), "gap_free": run(0.02), "no_rigid_toe": run(0.035)}
    }
    m["meta"] = {"gap": "typical"}
    text = write_report(m, tmp_path, 15, {}).read_text()
    assert (
        "| platform_trolley | nominal | 0.160 | 0.080 | 0.360 | 0.050 | 0.020 | 0.100 | 0.020 | 0.010 | 0.050 |" in text
    )
    assert "| platform_trolley | weighted | +62 % | +40 % | +10 % |" in text
    assert "| platform_trolley/nominal | no_rigid_toe | 0.035 | 0.100 | +0.0150 | +50 % | done |" in text
    assert "**With and without the reality gap.**" in text and "| storage_box |" in text
