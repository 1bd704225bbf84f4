"""The reduced ``make evaluate`` (short drives, two conditions, one short leg) end to end.

Runs the real pipeline - twin, online residual, MPC in tracking mode, nav.loop - so that the
evaluation cannot rot; the full evaluation's claims are checked in REPORT.md, not here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "nominal"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reduced_run(tmp_path_factory):
    assert (MODEL / "model.json").is_file(), f"the shipped model is missing: {MODEL}"
    from experiments.config import reduced_config
    from experiments.runner import run_evaluation

    out = tmp_path_factory.mktemp("reports")
    lines: list[str] = []
    cfg = reduced_config(legs_glob=str(REPO / "scenarios" / "leg*.toml"))
    metrics, code = run_evaluation(MODEL, out, cfg, log=lines.append, workers=2)  # the process pool, as make evaluate
    return out, metrics, code, lines


def test_reduced_evaluation_runs_every_experiment_without_errors(reduced_run):
    out, metrics, code, lines = reduced_run
    assert code == 0, (out / "errors.log").read_text() if (out / "errors.log").exists() else lines
    assert any("wall time" in s for s in lines)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert {"generalization", "tracking", "transport", "ablations"} <= set(on_disk)
    assert (out / "REPORT.md").read_text().startswith("# trailer-twin")


def test_reduced_generalization_curves(reduced_run):
    out, metrics, _, _ = reduced_run
    gen = metrics["generalization"]
    assert set(gen) == {"trolley_light", "flight_case_heavy"}
    for cond, curves in gen.items():
        assert set(curves) == {"nominal", "unweighted", "weighted", "adaptive"}
        for y in curves.values():
            assert len(y) == 30 and np.all(np.isfinite(y))
        # rolling errors accumulate: the 30-step prediction is worse than the 1-step one
        assert curves["nominal"][-1] > curves["nominal"][0]
        assert (out / f"generalization_{cond}.png").exists()
    assert set(metrics["ablations"]["n_c"]["trolley_light"]) == {"5", "15", "30", "unweighted"}


def test_reduced_tracking_follows_the_figure_eight(reduced_run):
    out, metrics, _, _ = reduced_run
    tr = metrics["tracking"]["platform_trolley"]
    assert set(tr) == {"nominal", "weighted", "adaptive"}
    for model in tr:
        e = tr[model]
        assert set(e) >= {"mean_m", "std_m", "max_m"}
        assert 0.0 <= e["mean_m"] < 0.5 and e["max_m"] < 1.5  # it tracks (a lost trailer is metres off)
    assert (out / "tracking_platform_trolley.png").exists()
    # with the robot's error sources on and the stack compensating them
    d = metrics["meta"]["details"]["tracking"]["platform_trolley/adaptive"]
    assert d["errors_on"] and d["latency_compensation"]


def test_reduced_transport_leg_result_and_plots(reduced_run):
    from nav.loop.result import RESULT_KEYS

    out, metrics, _, _ = reduced_run
    legs = metrics["transport"]
    assert len(legs) == 1
    r = legs[0]
    for k in RESULT_KEYS:
        assert k in r
    assert not r["collision"] and r["errors_on"]
    name = r["scenario"]
    assert (out / "transport" / name / "result.json").exists()
    assert (out / f"transport_{name}_omega.png").exists() and (out / f"transport_{name}_controls.png").exists()
    s = np.load(out / "transport" / name / "series.npz")
    assert s["t_s"].size > 50 and np.isfinite(s["omega_pred"]).sum() > 50


def test_reduced_payload_sensitivity_is_measured_and_written(reduced_run):
    out, metrics, _, _ = reduced_run
    sens = metrics["sensitivity"]
    assert (sens["heavy_kg"], sens["light_kg"]) == (60.0, 10.0)
    r = sens["trailers"]["platform_trolley"]
    # the same course with 60 vs 10 kg: not identical runs, and a hitch angle that stays physical
    assert r["rms_hitch_deg"] > 0.0 and r["rms_yaw_rate_rad_s"] > 0.0 and r["max_abs_hitch_heavy_deg"] < 90.0
    table = (out / "payload_sensitivity.md").read_text()
    assert "| platform_trolley | 0.11 deg |" in table  # the recorded 'before' beside the measurement
    assert json.loads((out / "payload_sensitivity.json").read_text())["trailers"]["platform_trolley"] == r
    assert "## 5. Payload sensitivity" in (out / "REPORT.md").read_text()


def test_reduced_runs_on_the_gap_profile_with_the_gap_free_run_beside_it(reduced_run):
    """Tracking and generalization ran on the typical gap's specimen (their details say so) and again gap-free; the
    two differ (another physical trailer), and REPORT.md puts them side by side."""
    out, metrics, _, _ = reduced_run
    assert metrics["meta"]["gap"] == "typical"
    det = metrics["meta"]["details"]
    assert det["tracking"]["platform_trolley/nominal"]["gap"] == "typical"
    assert det["generalization"]["trolley_light"]["gap"] == "typical"
    free = metrics["gap_free"]
    assert set(free["generalization"]) == set(metrics["generalization"])
    assert set(free["tracking"]["platform_trolley"]) == {"nominal", "weighted", "adaptive"}
    assert det["gap_free"]["tracking"]["platform_trolley/nominal"]["gap"] == "none"
    assert det["gap_free"]["generalization"]["flight_case_heavy"]["gap"] == "none"
    for model in ("nominal", "weighted", "adaptive"):
        assert free["tracking"]["platform_trolley"][model] != metrics["tracking"]["platform_trolley"][model]
    for cond in metrics["generalization"]:
        assert free["generalization"][cond]["nominal"] != metrics["generalization"][cond]["nominal"]
    report = (out / "REPORT.md").read_text()
    assert "**Table I with and without the reality gap.**" in report
    assert "**With and without the reality gap.**" in report
    assert "| platform_trolley | weighted | +62 % |" in report  # the paper's gain beside ours
    assert "f + e beats f by > 2 sd at k = 1..5 in" in report
