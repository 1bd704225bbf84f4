"""The experiments' registries, task results and typed metrics records (fast: no simulation)."""

from __future__ import annotations

import dataclasses
import json
import pickle

import pytest

from experiments.config import CONDITION_NAMES
from experiments.generalization import ConditionUnavailable
from experiments.records import (
    Curves,
    ErrorSourceRun,
    Failure,
    GapFree,
    GeneralizationDetails,
    Meta,
    Metrics,
    Sensitivity,
    TrackingErrors,
)
from experiments.registry import CONDITIONS, ModelKind, Registry
from experiments.tasks import TASKS, TaskCall, TaskStatus, call, task

if "_test_echo" not in TASKS:

    @task("_test_echo", scale=2)
    def _echo(x: int, scale: int) -> int:
        return x * scale

    @task("_test_boom")
    def _boom() -> None:
        raise RuntimeError("boom\nsecond line")

    @task("_test_unavailable")
    def _unavailable() -> None:
        raise ConditionUnavailable("trailer 'x' is not in this twin")


def test_conditions_registry_loads_by_name_with_overrides():
    assert CONDITIONS.names() == CONDITION_NAMES
    base = CONDITIONS["trolley_light"]
    heavier = CONDITIONS.load("trolley_light", payload_kg=20.0)
    assert heavier.payload_kg == 20.0 and heavier.trailer == base.trailer and base.payload_kg == 10.0
    assert CONDITIONS.load("trolley_light") is base
    with pytest.raises(KeyError, match="unknown condition 'nope' \\(valid: trolley_light, "):
        CONDITIONS["nope"]
    with pytest.raises(ValueError, match="registered twice"):
        Registry("thing", {"a": 1}).register("a", 2)


def test_a_task_is_bound_by_name_runs_and_reports_its_status():
    job = TASKS.load("_test_echo", x=3)
    assert job == TaskCall("_test_echo", {"x": 3, "scale": 2}) and pickle.loads(pickle.dumps(job)) == job
    assert TaskCall("t", {"leg": "scenarios/a.toml", "model": "m", "out": "o"}).label() == "scenarios/a.toml m"
    assert TaskCall("t", {"name": "v", "overrides": {}}).label() == "v"
    ok = call(job)
    assert ok.status is TaskStatus.OK and ok.ok and ok.value == 6
    assert call(TASKS.load("_test_echo", x=3, scale=5)).value == 15
    bad = call(TASKS.load("_test_boom"))
    assert bad.status is TaskStatus.FAILED and not bad.ok
    assert bad.error == "RuntimeError: boom" and "Traceback" in bad.traceback
    na = call(TASKS.load("_test_unavailable"))
    assert na.status is TaskStatus.UNAVAILABLE and na.error == "trailer 'x' is not in this twin"
    assert {"generalization", "tracking", "transport", "ablation_variant", "ablation_shipped", "sensitivity"} <= set(
        TASKS.names()
    )


def test_model_kinds():
    assert [k.value for k in ModelKind] == ["nominal", "weighted", "adaptive"]
    assert ModelKind.parse("weighted") is ModelKind.WEIGHTED and ModelKind.WEIGHTED == "weighted"
    with pytest.raises(ValueError, match="model_kind must be one of \\('nominal', 'weighted', 'adaptive'\\)"):
        ModelKind.parse("best")
    assert not ModelKind.NOMINAL.learns and ModelKind.ADAPTIVE.weighting == "adaptive"
    assert ModelKind.WEIGHTED.weighting == "eq8"

    class Res:
        s_e, active = 1, 1

        def lambdas(self, n):
            return [0.5] * n

    assert [k.s_e(Res()) for k in ModelKind] == [0, 1, 1]
    assert ModelKind.WEIGHTED.lambdas(Res(), 3) is None and ModelKind.ADAPTIVE.lambdas(Res(), 3) == [0.5] * 3
    assert json.loads(json.dumps({ModelKind.NOMINAL: ModelKind.ADAPTIVE})) == {"nominal": "adaptive"}


def test_records_serialize_to_the_metrics_json_entries():
    c = Curves([1.0], [2.0], [3.0], [4.0])
    assert list(c.to_json()) == ["nominal", "unweighted", "weighted", "adaptive"]
    assert "adaptive" not in Curves([1.0], [2.0], [3.0]).to_json()
    d = GeneralizationDetails(
        ticks=10,
        windows=5,
        score_from_tick=2,
        rmse_full_course_k1_kN={"nominal": [0.1, 0.2]},
        duration_s=1.0,
        s_e_fraction=0.5,
        omega_std=0.1,
        max_abs_hitch_rad=0.2,
        residual_update_ms_median=1.0,
        noise={},
        errors_on=True,
        gap="typical",
        cross_check_key="rmse_vs_true_k1_kN",
        cross_check={"nominal": [0.1, 0.2]},
    )
    keys = list(d.to_json())
    assert keys[-1] == "rmse_vs_true_k1_kN" and "cross_check" not in keys and "cross_check_key" not in keys
    e = TrackingErrors(0.1, 0.05, 0.3)
    assert ErrorSourceRun.of(e, True).to_json() == {"mean_m": 0.1, "std_m": 0.05, "max_m": 0.3, "completed": True}
    m = Metrics(generalization={"a": c, "b": Failure("X: y")}, tracking={"t": {"nominal": e}})
    out = m.to_json()
    assert list(out) == ["generalization", "tracking", "transport", "ablations", "regression"]
    assert out["generalization"]["b"] == {"error": "X: y"}
    m.sensitivity = Sensitivity(60.0, 10.0, {"t": {"rms_hitch_deg": 1.0}})
    m.meta = Meta("m", False, [], None, "pc", 2, 1.0, "d", "measured", {"tracking": {}}, [])
    assert list(m.to_json())[-2:] == ["sensitivity", "meta"]
    m.gap_free = GapFree(generalization={"a": c}, tracking={"t": {"nominal": e}})
    assert list(m.to_json())[-3:] == ["gap_free", "sensitivity", "meta"]
    assert m.to_json()["gap_free"] == {
        "generalization": {"a": c.to_json()},
        "tracking": {"t": {"nominal": e.to_json()}},
    }
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.mean_m = 0.0  # type: ignore[misc]
