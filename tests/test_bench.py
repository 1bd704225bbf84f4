"""The ``make bench`` harness: exact docs/architecture.md keys, error entries for missing components, table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `benchmarks` is a top-level folder run from the repo root, not installed
    sys.path.insert(0, str(REPO))

from benchmarks.harness import check, collect, format_table  # noqa: E402

KEYS = [
    "machine",
    "twin",
    "datagen_paper_scale_s",
    "datagen_scaling",
    "train_paper_scale_s",
    "residual_update_ms",
    "mpc_ms",
    "hybrid_astar_ms",
    "tick_ms",
    "dds_roundtrip_ms",
]


def _fake_fns(**override):
    fns = {
        "twin": lambda: {
            "platform_trolley": {"rtf": 250.0, "overhead_vs_mj_step": 1.1, "extra": 3},
            "flight_case": {"rtf": 90.0, "overhead_vs_mj_step": 1.2},
        },
        "datagen": lambda: {"datagen_paper_scale_s": 21.0, "trajectories": 40},
        "scaling": lambda: {
            "local": {"1": {"wall_s": 10.0, "efficiency": 1.0}, "2": {"wall_s": 5.5, "efficiency": 10 / 11}},
            "ray": {"1": {"wall_s": 11.0, "efficiency": 1.0}, "2": {"wall_s": 7.0, "efficiency": 11 / 14}},
            "ray_overhead_vs_local": {"1": 1.1, "2": 7.0 / 5.5},
            "workload": "16 x 500",
        },
        "train": lambda: 150.0,
        "residual": lambda: {"residual_update_ms": {"median": 2.0, "p99": 4.0}},
        "mpc": lambda: {"median": 4.0, "p99": 12.0, "obstacles": 10, "max": 30.0},
        "astar": lambda: {
            "median": 40.0,
            "p99": 90.0,
            "maps": {"384_7pct": {"median": 9.0, "p90": 15.0, "solved": 20, "seeds": 20, "expansions_median": 40}},
            "expansion_us": {"core": 8.0, "python": 120.0},
            "expansion_speedup": 15.0,
            "same_path_as_python": "5/5",
            "core": "c",
        },
        "tick": lambda: {"median": 12.0, "p99": 20.0, "loop_tick_p99": 22.0, "scenario": "demo"},
        "dds": lambda: {
            "median": 2.5,
            "p99": 9.0,
            "n": 300,
            "server_step_ms": {"median": 1.0},
            "closed_loop": {"tick_ms": {"median": 30.0, "p99": 70.0}, "late_ticks": 2, "ticks": 160},
        },
    }
    fns.update(override)
    return fns


def test_collect_writes_exactly_the_design_keys_and_drops_extras():
    bench, raw = collect(fns=_fake_fns(), log=lambda s: None)
    assert list(bench) == KEYS
    assert bench["twin"]["platform_trolley"] == {"rtf": 250.0, "overhead_vs_mj_step": 1.1}
    assert bench["datagen_paper_scale_s"] == 21.0 and bench["train_paper_scale_s"] == 150.0
    assert bench["residual_update_ms"] == {"median": 2.0, "p99": 4.0}
    assert bench["mpc_ms"] == {"median": 4.0, "p99": 12.0, "obstacles": 10}
    assert bench["hybrid_astar_ms"] == {
        "median": 40.0,
        "maps": {"384_7pct": {"median": 9.0, "p90": 15.0, "solved": 20, "seeds": 20}},
        "expansion_us": {"core": 8.0, "python": 120.0},
        "expansion_speedup": 15.0,
        "same_path_as_python": "5/5",
        "core": "c",
    }
    assert "120.0 us per expansion in Python, 8.0 us compiled (15.0x)" in format_table(bench)
    assert bench["dds_roundtrip_ms"] == {
        "median": 2.5,
        "p99": 9.0,
        "closed_loop_tick_ms": {"median": 30.0, "p99": 70.0},
        "closed_loop_late_ticks": 2,
        "closed_loop_ticks": 160,
    }
    assert "command -> /odom 2.50 ms median" in format_table(bench)
    assert bench["datagen_scaling"] == {
        "local": {"1": {"wall_s": 10.0, "efficiency": 1.0}, "2": {"wall_s": 5.5, "efficiency": 10 / 11}},
        "ray": {"1": {"wall_s": 11.0, "efficiency": 1.0}, "2": {"wall_s": 7.0, "efficiency": 11 / 14}},
        "ray_overhead_vs_local": {"1": 1.1, "2": 7.0 / 5.5},
    }  # 'workload' stays in the raw output
    assert bench["tick_ms"] == {"median": 12.0, "p99": 20.0, "loop_tick_p99": 22.0}
    assert raw["datagen"]["trajectories"] == 40  # raw outputs kept for bench_raw.json
    rows = {r["metric"]: r for r in check(bench)}
    assert rows["twin.platform_trolley.rtf"]["ok"] and not rows["twin.flight_case.rtf"]["ok"]  # 90 < 100
    assert rows["datagen_scaling.local.2.efficiency"]["ok"] and not rows["datagen_scaling.ray.2.efficiency"]["ok"]
    assert (
        rows["datagen_scaling.ray_overhead_vs_local.1"]["ok"]
        and not rows["datagen_scaling.ray_overhead_vs_local.2"]["ok"]
    )
    assert all(r["ok"] is not None for r in rows.values())


def test_missing_component_is_an_error_entry_not_a_crash():
    def boom():
        raise ModuleNotFoundError("No module named 'nav.planner.bench'")

    bench, _ = collect(fns=_fake_fns(astar=boom, train=lambda: {"nothing": 1}), log=lambda s: None)
    assert list(bench) == KEYS
    assert "astar" in bench["hybrid_astar_ms"]["error"] and "nav.planner.bench" in bench["hybrid_astar_ms"]["error"]
    assert "train" in bench["train_paper_scale_s"]["error"]
    # a backend that failed inside the scaling section is reported as failed, the other still counts
    bench, _ = collect(
        fns=_fake_fns(
            scaling=lambda: {
                "local": {"1": {"wall_s": 9.0, "efficiency": 1.0}},
                "ray": {"error": "ray: RayBackendError: no ray"},
            }
        ),
        log=lambda s: None,
    )
    sc = bench["datagen_scaling"]
    assert sc["local"] == {"1": {"wall_s": 9.0, "efficiency": 1.0}} and "no ray" in sc["ray"]["error"]
    assert "error" in sc["ray_overhead_vs_local"]
    rows = {r["metric"]: r for r in check(bench)}
    assert rows["datagen_scaling.ray.2.efficiency"]["ok"] is None  # an ERROR row, not a figure
    table = format_table(bench)
    assert "ERROR" in table and "MISSED" in table  # flight_case rtf 90 < 100
    assert "hybrid_astar_ms.median" in table


def test_cli_writes_json_and_refuses_unknown_component(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--out", str(tmp_path / "b.json"), "--only", "nope"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "nope" in p.stderr and not (tmp_path / "b.json").exists()
    # a run of one cheap component still writes every key (the rest as 'skipped' entries)
    p = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--out", str(tmp_path / "b.json"), "--only", "residual"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    data = json.loads((tmp_path / "b.json").read_text())
    assert list(data) == KEYS
    assert data["mpc_ms"] == {"skipped": "left out with --only"} and "error" not in data["tick_ms"]
    assert "residual_update_ms" in p.stdout
    table = {ln.split()[0]: ln for ln in p.stdout.splitlines() if ln.startswith(("mpc_ms", "residual_update_ms"))}
    assert table["mpc_ms.median"].rstrip().endswith("skipped: left out with --only")
    assert "ERROR" not in p.stdout and "ERROR" not in table["residual_update_ms.median"]


@pytest.mark.parametrize("bad", ["reports/bench.txt"])
def test_cli_refuses_non_json_out(tmp_path, bad):
    p = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--out", str(tmp_path / bad)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and ".json" in p.stderr


def test_training_section_trains_on_the_dataset_the_datagen_section_made(tmp_path):
    from benchmarks.harness import BenchContext

    ctx = BenchContext(workdir=tmp_path)
    assert ctx.train_data() is None  # run alone: the training bench generates its own
    made = ctx.datagen_out()
    made.write_bytes(b"stand-in for the generated file")
    ctx.paper_dataset = made
    assert ctx.train_data() == str(made)
    assert BenchContext(data_path="given.h5", workdir=tmp_path, paper_dataset=made).train_data() == "given.h5"


def test_twin_entry_carries_the_mj_step_ceiling_and_profile_and_the_table_prints_them():
    prof = {"share_of_mj_step": {"fwdPosition": 0.4, "fwdConstraint": 0.45, "collision": 0.1}, "max_ncon": 8}
    twin = {
        "platform_trolley": {
            "rtf": 60.0,
            "overhead_vs_mj_step": 1.3,
            "rtf_cpu": 80.0,
            "mj_step_us_cpu": 18.0,
            "rtf_bare_mj_step_cpu": 111.1,
            "profile": prof,
        }
    }
    bench, _ = collect(fns=_fake_fns(twin=lambda: twin), log=lambda s: None)
    assert bench["twin"]["platform_trolley"] == {
        "rtf": 60.0,
        "overhead_vs_mj_step": 1.3,
        "rtf_cpu": 80.0,
        "mj_step_us_cpu": 18.0,
        "rtf_bare_mj_step_cpu": 111.1,
        "solver_share": 0.45,
        "position_share": 0.4,
        "collision_share": 0.1,
    }
    table = format_table(bench)
    assert "bare mj_step 18.0 us per 2 ms step caps it at 111x" in table
    assert "constraint solver 45 %" in table and "collision 10 %" in table


def test_twin_entry_carries_the_step_profile_and_the_table_prints_it():
    step = {"python_us": 150.0, "mj_step_us": 800.0, "rest_us": 14.0, "parts_us": {"observe": 60.0, "slider": 0.4}}
    twin = {"storage_box": {"rtf": 90.0, "overhead_vs_mj_step": 1.2, "step_profile": step}}
    bench, _ = collect(fns=_fake_fns(twin=lambda: twin), log=lambda s: None)
    e = bench["twin"]["storage_box"]
    assert e["step_python_us"] == 150.0 and e["step_mj_step_us"] == 800.0
    assert e["step_parts_us"] == {"observe": 60.0, "slider": 0.4}
    table = format_table(bench)
    assert "Twin.step's own cost 150 us per tick against mj_step's 800 us (observe 60)" in table


def test_twin_step_profile_times_the_parts_of_a_real_step_and_leaves_mj_step_as_it_was():
    import mujoco

    from benchmarks.twin_bench import twin_step_profile

    before = mujoco.mj_step
    prof = twin_step_profile("storage_box", sim_s=1.0)
    assert mujoco.mj_step is before  # restored
    parts = prof["parts_us"]
    for k in ("low_level", "slider", "observe", "of_which_lidar_scan", "health_and_tyre_loads"):
        assert parts[k] > 0.0, k
    assert parts["of_which_lidar_scan"] < parts["observe"]  # nested inside it
    assert "of_which_wheel_loads" not in parts  # the box has no trailer tyres
    assert prof["python_us"] > 0.0 and prof["mj_step_us"] > 0.0
    assert prof["rest_us"] < prof["python_us"]


def test_left_out_sections_are_skipped_rows_that_strict_does_not_count(tmp_path, monkeypatch):
    import benchmarks.__main__ as bench_main
    import benchmarks.harness as harness

    real_collect = harness.collect

    def fake_collect(data, model, comps):
        return real_collect(data, model, comps, log=lambda s: None, fns=_fake_fns())

    monkeypatch.setattr(bench_main, "collect", fake_collect)
    out = tmp_path / "b.json"
    assert bench_main.main(["--out", str(out), "--only", "residual", "--strict"]) == 0  # its target met
    data = json.loads(out.read_text())
    assert data["hybrid_astar_ms"] == {"skipped": "left out with --only"}
    rows = {r["metric"]: r for r in check(data)}
    assert rows["hybrid_astar_ms.median"]["skipped"] and rows["hybrid_astar_ms.median"]["ok"] is None
    table = format_table(data)
    assert "ERROR" not in table and "hybrid_astar_ms.median" in table and "skipped: left out with --only" in table

    # a section that failed still fails --strict
    def boom():
        raise RuntimeError("no")

    monkeypatch.setattr(
        bench_main, "collect", lambda d, m, c: real_collect(d, m, c, log=lambda s: None, fns=_fake_fns(residual=boom))
    )
    assert bench_main.main(["--out", str(out), "--only", "residual", "--strict"]) == 1
