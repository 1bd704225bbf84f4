"""Collect the per-package benchmarks into the ``bench.json`` record (docs/architecture.md).

A component that is missing or fails becomes ``{"error": "<component>: <one line>"}`` in its slot
(never a crash), so the table shows what could be measured; one left out with ``--only`` is
``{"skipped": "left out with --only"}``, a "skipped" row in the table, not an ERROR. The raw return values of every
benchmark function go to ``bench_raw.json`` beside ``bench.json``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib
import math
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ttutil.machine import machine_description
from ttutil.progress import Waiting
from ttutil.words import counted

# (bench.json key path, comparison, target, unit) - the targets of docs/benchmarks.md
TARGETS: tuple[tuple[str, str, float, str], ...] = (
    ("twin.*.rtf", ">=", 100.0, "x real time"),
    ("twin.*.overhead_vs_mj_step", "<=", 1.3, "x mj_step"),
    ("datagen_paper_scale_s", "<=", 30.0, "s"),
    ("datagen_scaling.local.2.efficiency", ">=", 0.85, "wall(1)/(2 wall(2))"),
    ("datagen_scaling.ray.2.efficiency", ">=", 0.85, "wall(1)/(2 wall(2))"),
    ("datagen_scaling.ray_overhead_vs_local.1", "<=", 1.15, "x local"),
    ("datagen_scaling.ray_overhead_vs_local.2", "<=", 1.15, "x local"),
    ("train_paper_scale_s", "<=", 180.0, "s"),
    ("residual_update_ms.median", "<=", 5.0, "ms"),
    ("mpc_ms.median", "<=", 5.0, "ms"),
    ("mpc_ms.p99", "<=", 15.0, "ms"),
    ("hybrid_astar_ms.median", "<=", 100.0, "ms"),
    ("hybrid_astar_ms.maps.*.p90", "<=", 200.0, "ms"),  # random-box maps, 20 seeds each (planner_bench)
    ("hybrid_astar_ms.maps.*.solved", ">=", 19.0, "of 20"),
    ("hybrid_astar_ms.expansion_speedup", ">=", 10.0, "x (Python/core)"),
    ("tick_ms.median", "<=", 25.0, "ms"),
    ("tick_ms.loop_tick_p99", "<=", 25.0, "ms"),  # the whole tick, planning outside it (nav.loop.async_plan)
)
TICK_SCENARIO = "scenarios/demo.toml"
TICK_TIME_LIMIT_S = 30.0  # a 300-tick closed-loop run is plenty for median / p99


def _err(component: str, exc: BaseException) -> dict:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return {"error": f"{component}: {type(exc).__name__}{': ' + msg if msg else ''}"}


def _num(v: Any) -> float:
    f = float(v)
    if not math.isfinite(f):
        raise ValueError(f"non-finite value {v}")
    return f


def _pick(raw: Any, keys: tuple[str, ...]) -> float:
    """A number from a bench function's return: the number itself, or the first of ``keys``."""
    if isinstance(raw, (int, float, np.floating, np.integer)):
        return _num(raw)
    if isinstance(raw, dict):
        for k in keys:
            if k in raw:
                v = raw[k]
                return _pick(v, keys) if isinstance(v, dict) else _num(v)
    if dataclasses.is_dataclass(raw) and not isinstance(raw, type):
        return _pick(dataclasses.asdict(raw), keys)
    raise KeyError(f"no {'/'.join(keys)} in {type(raw).__name__} {str(raw)[:80]}")


def _stats(raw: Any, keys: tuple[str, ...], nest: tuple[str, ...] = ()) -> dict:
    """``{k: float}`` for each k (from a dict, possibly nested under one of ``nest``)."""
    if dataclasses.is_dataclass(raw) and not isinstance(raw, type):
        raw = dataclasses.asdict(raw)
    if not isinstance(raw, dict):
        raise TypeError(f"expected a dict, got {type(raw).__name__}")
    for n in nest:
        if n in raw and isinstance(raw[n], dict):
            raw = raw[n]
            break
    return {k: _num(raw[k]) if k != "obstacles" else int(raw[k]) for k in keys}


def _twin(raw: Any) -> dict:
    if not isinstance(raw, dict) or not raw:
        raise TypeError(f"twin bench returned {type(raw).__name__}, expected {{trailer: {{rtf, overhead_vs_mj_step}}}}")
    raw = raw.get("twin", raw)
    out = {}
    for t, v in raw.items():
        if not isinstance(v, dict):
            continue
        e: dict[str, Any] = {"rtf": _num(v["rtf"]), "overhead_vs_mj_step": _num(v["overhead_vs_mj_step"])}
        # where mj_step itself is the limit (docs/benchmarks.md): its cost, the ceiling it sets, its profile
        for k in ("rtf_cpu", "mj_step_us_cpu", "rtf_bare_mj_step_cpu"):
            if k in v:
                e[k] = _num(v[k])
        share = v.get("profile", {}).get("share_of_mj_step") if isinstance(v.get("profile"), dict) else None
        if isinstance(share, dict):
            for k, stage in (("solver_share", "fwdConstraint"), ("position_share", "fwdPosition")):
                if stage in share:
                    e[k] = _num(share[stage])
            if "collision" in share:
                e["collision_share"] = _num(share["collision"])
        sp = v.get("step_profile")
        if isinstance(sp, dict) and "python_us" in sp:  # the twin's own cost per control tick, and its parts
            e["step_python_us"] = _num(sp["python_us"])
            e["step_mj_step_us"] = _num(sp["mj_step_us"])
            e["step_parts_us"] = {str(k): _num(x) for k, x in sp.get("parts_us", {}).items()}
        out[str(t)] = e
    return out


def _astar(raw: Any) -> dict:
    """The slalom courses' median, then (where measured) the random-box maps: per map median, p90,
    solved of seeds; the cost per expansion of the compiled core and the Python search, their ratio."""
    out: dict[str, Any] = _stats(raw, ("median",), ("hybrid_astar_ms", "astar_ms"))
    maps = raw.get("maps") if isinstance(raw, dict) else None
    if isinstance(maps, dict):
        out["maps"] = {
            str(k): {
                "median": _num(v["median"]),
                "p90": _num(v["p90"]),
                "solved": int(v["solved"]),
                "seeds": int(v["seeds"]),
            }
            for k, v in maps.items()
        }
        out["expansion_us"] = {str(k): _num(v) for k, v in raw["expansion_us"].items()}
        out["expansion_speedup"] = _num(raw["expansion_speedup"])
        out["same_path_as_python"] = str(raw["same_path_as_python"])
        out["core"] = str(raw["core"])
    return out


def _dds(raw: Any) -> dict:
    """Round trip {median, p99} (docs/benchmarks.md), plus the closed loop's tick over DDS when it ran."""
    out = _stats(raw, ("median", "p99"), ("dds_roundtrip_ms",))
    loop = raw.get("closed_loop") if isinstance(raw, dict) else None
    if isinstance(loop, dict) and isinstance(loop.get("tick_ms"), dict):
        out["closed_loop_tick_ms"] = {"median": _num(loop["tick_ms"]["median"]), "p99": _num(loop["tick_ms"]["p99"])}
        out["closed_loop_late_ticks"] = int(loop.get("late_ticks") or 0)
        out["closed_loop_ticks"] = int(loop.get("ticks") or 0)
    return out


def _run(component: str, fn: Callable[[], Any], convert: Callable[[Any], Any], raw_out: dict, log) -> Any:
    t0 = time.perf_counter()
    try:
        raw = fn()
        raw_out[component] = raw
        val = convert(raw)
        log(f"  {component}: done in {time.perf_counter() - t0:.1f} s")
        return val
    except Exception as exc:  # noqa: BLE001 - a missing component is an entry, not a crash
        raw_out[component] = {"error": traceback.format_exc()}
        e = _err(component, exc)
        log(f"  {component}: {e['error']}")
        return e


def _scaling(raw: Any) -> dict:
    """``{BACKEND: {WORKERS: {wall_s, efficiency[, startup_s]}}, "ray_overhead_vs_local": {WORKERS: f}}``
    (``startup_s``: the local pool's worker start-up, inside its wall time); a backend that failed keeps
    its ``{"error": ...}`` entry."""
    if not isinstance(raw, dict):
        raise TypeError(f"datagen scaling bench returned {type(raw).__name__}")
    out: dict[str, Any] = {}
    for backend in ("local", "ray"):
        v = raw.get(backend)
        if not isinstance(v, dict):
            out[backend] = {"error": f"scaling: {backend} not measured"}
        elif "error" in v:
            out[backend] = {"error": str(v["error"])}
        else:
            out[backend] = {
                str(n): {
                    "wall_s": _num(r["wall_s"]),
                    "efficiency": _num(r["efficiency"]),
                    **({"startup_s": _num(r["startup_s"])} if "startup_s" in r else {}),
                }
                for n, r in v.items()
            }
    ov = raw.get("ray_overhead_vs_local")
    out["ray_overhead_vs_local"] = (
        {str(n): _num(x) for n, x in ov.items()} if isinstance(ov, dict) else {"error": "scaling: needs both backends"}
    )
    return out


@dataclasses.dataclass(frozen=True)
class Section:
    """One ``make bench`` section: ``component`` (its ``--only`` name), ``key`` (its bench.json key),
    ``run(ctx)`` (the measurement; it makes the data it needs) and ``convert(raw)`` (raw -> the
    record's value). To add a section, append one to :data:`SECTIONS` (and its targets to TARGETS)."""

    component: str
    key: str
    run: Callable[[BenchContext], Any]
    convert: Callable[[Any], Any]


@dataclasses.dataclass
class BenchContext:
    """What the sections share: the user's ``--data`` / ``--model``, a work folder for the run, and
    the paper-scale dataset once the datagen section has made it (the training section trains on it
    instead of generating its own)."""

    data_path: str | None = None  # a dataset for the training bench; None: the generated one
    model_dir: str = "models/nominal"
    workdir: Path | None = None
    paper_dataset: Path | None = None

    def datagen_out(self) -> Path | None:
        return None if self.workdir is None else self.workdir / "rollouts.h5"

    def train_data(self) -> str | None:
        if self.data_path is not None:
            return self.data_path
        if self.paper_dataset is not None and self.paper_dataset.exists():
            return str(self.paper_dataset)
        return None


def _datagen_section(ctx: BenchContext) -> Any:
    out = ctx.datagen_out()
    wall = _lazy("benchmarks.datagen_bench", "run_datagen_bench", out=out)()
    ctx.paper_dataset = out
    return wall


def _lazy(mod: str, name: str, *args: Any, **kwargs: Any) -> Callable[[], Any]:
    def call() -> Any:
        return getattr(importlib.import_module(mod), name)(*args, **kwargs)

    return call


SECTIONS: tuple[Section, ...] = (
    Section("twin", "twin", lambda c: _lazy("benchmarks.twin_bench", "run_twin_bench")(), _twin),
    Section(
        "datagen",
        "datagen_paper_scale_s",
        _datagen_section,
        lambda r: _pick(r, ("datagen_paper_scale_s", "paper_scale_s", "wall_s", "seconds")),
    ),
    Section("scaling", "datagen_scaling", lambda c: _lazy("benchmarks.datagen_bench", "run_scaling_bench")(), _scaling),
    Section(
        "train",
        "train_paper_scale_s",
        lambda c: _lazy("benchmarks.training_bench", "run_train_bench", c.train_data())(),
        lambda r: _pick(r, ("train_paper_scale_s", "paper_scale_s", "wall_s", "seconds")),
    ),
    Section(
        "residual",
        "residual_update_ms",
        lambda c: _lazy("benchmarks.training_bench", "run_residual_bench", c.model_dir)(),
        lambda r: _stats(r, ("median", "p99"), ("residual_update_ms", "update_ms")),
    ),
    Section(
        "mpc",
        "mpc_ms",
        lambda c: _lazy("benchmarks.mpc_bench", "run_mpc_bench", model_dir=c.model_dir)(),
        lambda r: _stats(r, ("median", "p99", "obstacles"), ("mpc_ms",)),
    ),
    Section("astar", "hybrid_astar_ms", lambda c: _lazy("benchmarks.planner_bench", "run_planner_bench")(), _astar),
    Section(
        "tick",
        "tick_ms",
        lambda c: _lazy("benchmarks.tick_bench", "measure_tick", model_dir=c.model_dir)(),
        lambda r: {
            **_stats(r, ("median", "p99"), ("tick_ms",)),
            **({"loop_tick_p99": _num(r["loop_tick_p99"])} if isinstance(r, dict) and "loop_tick_p99" in r else {}),
        },
    ),
    # ROS 2 over DDS (ros2edge.bench): command -> resulting /odom against twin serve, loopback
    Section(
        "dds",
        "dds_roundtrip_ms",
        lambda c: _lazy("ros2edge.bench", "run_dds_bench", "scenarios/ci_short.toml", c.model_dir)(),
        _dds,
    ),
)
COMPONENTS: tuple[str, ...] = tuple(s.component for s in SECTIONS)


def collect(
    data_path: str | None = None,
    model_dir: str = "models/nominal",
    components: tuple[str, ...] = COMPONENTS,
    log: Callable[[str], None] = print,
    fns: dict[str, Callable[[], Any]] | None = None,
) -> tuple[dict, dict]:
    """Run the benchmarks; returns ``(bench, raw)``. ``fns`` overrides bench functions (tests)."""
    bench: dict[str, Any] = {"machine": machine_description()}
    raw: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench_") as work:
        ctx = BenchContext(data_path, model_dir, Path(work))
        for sec in SECTIONS:
            if sec.component not in components:
                bench[sec.key] = {"skipped": "left out with --only"}
                continue
            log(f"bench {sec.component} ...")
            fn: Callable[[], Any] = (fns or {}).get(sec.component) or functools.partial(sec.run, ctx)
            with _spinner(f"bench {sec.component}"):
                bench[sec.key] = _run(sec.component, fn, sec.convert, raw, log)
    return bench, raw


def _spinner(what: str):
    """On a terminal, a spinner with the seconds while a section runs (a section is silent for up to
    minutes); elsewhere nothing (the log has its start line)."""
    if not sys.stderr.isatty():
        return contextlib.nullcontext()
    return Waiting(what, after_s=1.0, force=True)


def _lookup(bench: dict, path: str) -> list[tuple[str, Any]]:
    """Values at a dotted path; ``*`` expands a dict level. Error entries come back as dicts."""
    items: list[tuple[str, Any]] = [("", bench)]
    for part in path.split("."):
        nxt = []
        for name, node in items:
            if isinstance(node, dict) and ("error" in node or "skipped" in node):
                nxt.append((name, node))
            elif part == "*" and isinstance(node, dict):
                nxt += [(f"{name}{k}.", v) for k, v in node.items()]
            elif isinstance(node, dict) and part in node:
                nxt.append((name, node[part]))
            else:
                nxt.append((name, {"error": "missing"}))
        items = nxt
    return items


def check(bench: dict) -> list[dict]:
    """Rows ``{metric, value, target, ok}`` for the table and the exit code."""
    rows = []
    for path, op, target, unit in TARGETS:
        for prefix, val in _lookup(bench, path):
            label = path.replace("*.", prefix) if "*" in path else path
            if isinstance(val, dict):
                rows.append(
                    {
                        "metric": label,
                        "value": None,
                        "error": val.get("error"),
                        "skipped": val.get("skipped"),
                        "target": f"{op} {target:g} {unit}",
                        "ok": None,
                    }
                )
                continue
            ok = val >= target if op == ">=" else val <= target
            rows.append({"metric": label, "value": float(val), "target": f"{op} {target:g} {unit}", "ok": bool(ok)})
    return rows


def format_table(bench: dict) -> str:
    rows = check(bench)
    w = max(len(r["metric"]) for r in rows) + 2
    lines = [
        f"machine: {bench.get('machine')}",
        f"{'metric':<{w}}{'measured':>12}  {'target':<22}result",
        "-" * (w + 46),
    ]
    for r in rows:
        if r.get("skipped"):
            lines.append(f"{r['metric']:<{w}}{'--':>12}  {r['target']:<22}skipped: {str(r['skipped'])[:70]}")
        elif r["value"] is None:
            lines.append(f"{r['metric']:<{w}}{'--':>12}  {r['target']:<22}ERROR {str(r['error'])[:70]}")
        else:
            lines.append(f"{r['metric']:<{w}}{r['value']:>12.3f}  {r['target']:<22}{'ok' if r['ok'] else 'MISSED'}")
    mpc = bench.get("mpc_ms")
    if isinstance(mpc, dict) and "obstacles" in mpc:
        lines.append(f"(MPC timed with {mpc['obstacles']} obstacle circles; paper: ~20 ms with ACADOS on an i7-1165G7)")
    ha = bench.get("hybrid_astar_ms")
    if isinstance(ha, dict) and isinstance(ha.get("maps"), dict):
        us = ha["expansion_us"]
        lines.append(
            f"hybrid A* ({ha['core']} core): {us['python']:.1f} us per expansion in Python, {us['core']:.1f} us "
            f"compiled ({ha['expansion_speedup']:.1f}x), same paths as Python {ha['same_path_as_python']}; "
            + ", ".join(
                f"{k} {v['median']:.0f}/{v['p90']:.0f} ms {v['solved']}/{v['seeds']}" for k, v in ha["maps"].items()
            )
            + " (median/p90, solved)"
        )
    tw = bench.get("twin")
    if isinstance(tw, dict) and "error" not in tw:
        for t, v in tw.items():
            if isinstance(v, dict) and "mj_step_us_cpu" in v and "rtf_bare_mj_step_cpu" in v:
                # the physics step is what the cap and the step's cost imply (rtf_bare = dt / t_step)
                step_ms = v["rtf_bare_mj_step_cpu"] * v["mj_step_us_cpu"] / 1e3
                line = (
                    f"twin {t}: CPU-time rtf {v.get('rtf_cpu', float('nan')):.0f}x; bare mj_step "
                    f"{v['mj_step_us_cpu']:.1f} us per {step_ms:.0f} ms step "
                    f"caps it at {v['rtf_bare_mj_step_cpu']:.0f}x"
                )
                if "solver_share" in v:
                    line += (
                        f" (of mj_step: constraint solver {100 * v['solver_share']:.0f} %, position stage "
                        f"{100 * v.get('position_share', float('nan')):.0f} % incl. collision "
                        f"{100 * v.get('collision_share', float('nan')):.0f} %)"
                    )
                lines.append(line)
            if isinstance(v, dict) and "step_python_us" in v:
                parts = v.get("step_parts_us", {})
                shown = [(k, x) for k, x in sorted(parts.items(), key=lambda kv: -kv[1]) if x >= 1.0][:6]
                lines.append(
                    f"twin {t}: Twin.step's own cost {v['step_python_us']:.0f} us per tick against mj_step's "
                    f"{v['step_mj_step_us']:.0f} us (" + ", ".join(f"{k} {x:.0f}" for k, x in shown) + ")"
                )
    sc = bench.get("datagen_scaling")
    if isinstance(sc, dict) and "error" not in sc:
        parts = []
        for backend in ("local", "ray"):
            v = sc.get(backend, {})
            if isinstance(v, dict) and "error" not in v:
                parts.append(
                    f"{backend} "
                    + ", ".join(
                        f"{counted(int(n), 'worker')} {r['wall_s']:.1f} s"
                        + (f" (of it worker start-up {r['startup_s']:.2f} s)" if "startup_s" in r else "")
                        for n, r in v.items()
                    )
                )
        if parts:
            lines.append("datagen scaling: " + "; ".join(parts))
    dds = bench.get("dds_roundtrip_ms")
    if isinstance(dds, dict) and "median" in dds:
        line = f"DDS (loopback, twin serve): command -> /odom {dds['median']:.2f} ms median / {dds['p99']:.2f} ms p99"
        tick = dds.get("closed_loop_tick_ms")
        if tick:
            line += (
                f"; closed-loop tick over DDS {tick['median']:.1f} ms median / {tick['p99']:.1f} ms p99, "
                f"{dds.get('closed_loop_late_ticks')} late of {dds.get('closed_loop_ticks')}"
            )
        lines.append(line)
    return "\n".join(lines)
