"""Orchestration of ``make evaluate``: run each experiment, plot, write metrics.json and REPORT.md.

Each experiment is isolated: if one fails (a missing component, a solver error) its entry in
``metrics.json`` becomes ``{"error": "<one line>"}``, the traceback goes to ``errors.log``, the
other experiments still run, and the command exits non-zero at the end.
"""

from __future__ import annotations

import datetime as _dt
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .config import CONDITIONS, EvalConfig
from .io_util import machine_description, write_json_atomic

SECTIONS: tuple[str, ...] = ("generalization", "tracking", "transport", "ablations")


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


class _Errors:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.items: list[str] = []

    def record(self, where: str, exc: BaseException) -> dict:
        line = _one_line(exc)
        self.items.append(f"[{where}] {line}\n{traceback.format_exc()}")
        return {"error": line}

    def flush(self) -> None:
        if self.items:
            self.path.write_text("\n".join(self.items))
        elif self.path.exists():
            self.path.unlink()


def run_generalization(model, cfg: EvalConfig, out: Path, log: Callable[[str], None], errors: _Errors) -> tuple[dict, dict]:
    from .generalization import run_condition, summarize
    from .plots import plot_generalization, plot_generalization_grid

    by_name = {c.name: c for c in CONDITIONS}
    gen: dict = {}
    nc_curves: dict = {}
    info: dict = {}
    for name in cfg.conditions:
        cond = by_name[name]
        t0 = time.perf_counter()
        try:
            run = run_condition(cond, model, cfg)
        except Exception as exc:  # noqa: BLE001 - isolate one condition
            gen[name] = errors.record(f"generalization/{name}", exc)
            log(f"  generalization {name}: FAILED {gen[name]['error']}")
            continue
        gen[name] = summarize(run, cfg.n_c)
        nc_curves[name] = {str(n): run.rmse[f"weighted_nc{n}"] for n in cfg.n_c_ablation} | {"unweighted": run.rmse["unweighted"]}
        info[name] = run.extras
        plot_generalization(gen[name], cond.label, out / f"generalization_{name}.png", cfg.n_c)
        log(f"  generalization {name}: {run.extras['ticks']} ticks, s_e=1 {100 * run.extras['s_e_fraction']:.0f} %, "
            f"RMSE k=1 nominal {gen[name]['nominal'][0]:.4f} weighted {gen[name]['weighted'][0]:.4f} rad/s ({time.perf_counter() - t0:.1f} s)")
    ok = {k: v for k, v in gen.items() if "error" not in v}
    if ok:
        plot_generalization_grid(ok, {c.name: c.label for c in CONDITIONS}, out / "generalization.png", cfg.n_c)
    return gen, {"n_c": nc_curves, "info": info}


def run_tracking_all(model, cfg: EvalConfig, out: Path, log, errors: _Errors) -> tuple[dict, dict]:
    from .plots import plot_tracking
    from .tracking import run_tracking

    res: dict = {}
    info: dict = {}
    for trailer in cfg.tracking_trailers:
        res[trailer] = {}
        paths = {}
        ref = None
        for kind in ("nominal", "weighted"):
            t0 = time.perf_counter()
            try:
                run = run_tracking(trailer, kind, model, cfg)
            except Exception as exc:  # noqa: BLE001
                res[trailer][kind] = errors.record(f"tracking/{trailer}/{kind}", exc)
                log(f"  tracking {trailer} {kind}: FAILED {res[trailer][kind]['error']}")
                continue
            res[trailer][kind] = run.errors
            info[f"{trailer}/{kind}"] = run.extras
            paths[kind] = run.trailer_xy
            ref = run.ref_xy
            log(f"  tracking {trailer} {kind}: mean {run.errors['mean_m']:.3f} m, max {run.errors['max_m']:.3f} m, "
                f"MPC median {run.extras.get('mpc_ms_median', float('nan')):.1f} ms ({time.perf_counter() - t0:.1f} s)")
        if ref is not None:
            plot_tracking(ref, paths, f"figure-8 tracking, {trailer}", out / f"tracking_{trailer}.png")
    return res, info


def run_transport_all(model_dir: Path, cfg: EvalConfig, out: Path, log, errors: _Errors) -> list:
    from .transport import leg_paths, run_leg

    legs = leg_paths(cfg)
    if not legs:
        raise FileNotFoundError(f"no transport scenarios match {cfg.legs_glob}")
    results = []
    for path in legs:
        t0 = time.perf_counter()
        try:
            r = run_leg(path, model_dir, out, cfg)
        except Exception as exc:  # noqa: BLE001
            r = {"scenario": path.stem} | errors.record(f"transport/{path.stem}", exc)
            log(f"  transport {path.stem}: FAILED {r['error']}")
            results.append(r)
            continue
        results.append(r)
        log(f"  transport {r.get('scenario')}: success={r.get('success')} collision={r.get('collision')} "
            f"time {r.get('time_s', float('nan')):.1f} s, clearance {r.get('min_clearance_m', float('nan')):.2f} m ({time.perf_counter() - t0:.1f} s)")
    return results


def run_evaluation(model_dir: str | Path, out_dir: str | Path, cfg: EvalConfig, sections: tuple[str, ...] = SECTIONS,
                   log: Callable[[str], None] = print) -> tuple[dict, int]:
    """Run the experiments; returns (metrics, exit code). ``model_dir`` is validated first."""
    from training.checkpoint import load_nominal

    t_start = time.perf_counter()
    model_dir = Path(model_dir)
    model = load_nominal(model_dir)  # CheckpointError (one line) before anything is written
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    errors = _Errors(out / "errors.log")
    write_json_atomic(out / "eval_config.json", {"model": str(model_dir), "sections": list(sections)} | cfg.to_dict())

    metrics: dict = {"generalization": {}, "tracking": {}, "transport": [], "ablations": {}}
    extras: dict = {}
    if "generalization" in sections:
        log("[1/4] generalization (open-loop turn course, online residual)")
        try:
            metrics["generalization"], g_extra = run_generalization(model, cfg, out, log, errors)
            extras["generalization"] = g_extra["info"]
            if g_extra["n_c"]:
                metrics["ablations"]["n_c"] = g_extra["n_c"]
        except Exception as exc:  # noqa: BLE001
            metrics["generalization"] = errors.record("generalization", exc)
    if "tracking" in sections:
        log("[2/4] tracking (figure-8, MPC tracking mode, nominal vs weighted)")
        try:
            metrics["tracking"], extras["tracking"] = run_tracking_all(model, cfg, out, log, errors)
        except Exception as exc:  # noqa: BLE001
            metrics["tracking"] = errors.record("tracking", exc)
    if "transport" in sections:
        log("[3/4] transport legs (nav.loop.run_scenario)")
        try:
            metrics["transport"] = run_transport_all(model_dir, cfg, out, log, errors)
        except Exception as exc:  # noqa: BLE001
            metrics["transport"] = errors.record("transport", exc)
    if "ablations" in sections and cfg.ablations:
        log("[4/4] ablations (loss, history, residual off)")
        try:
            from .ablations import run_ablations

            transport = metrics["transport"] if isinstance(metrics["transport"], list) else None
            metrics["ablations"].update(run_ablations(model_dir, model, cfg, out, log, errors, transport))
        except Exception as exc:  # noqa: BLE001
            metrics["ablations"]["error"] = errors.record("ablations", exc)["error"]

    wall_s = time.perf_counter() - t_start
    metrics["meta"] = {
        "model": str(model_dir),
        "reduced": cfg.reduced,
        "machine": machine_description(),
        "wall_s": wall_s,
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "truth": cfg.truth,
        "details": extras,
        "errors": [e.split("\n", 1)[0] for e in errors.items],
    }
    write_json_atomic(out / "metrics.json", metrics)
    from .report import write_report

    write_report(metrics, out, cfg.n_c, metrics["meta"])
    errors.flush()
    log(f"wrote {out / 'metrics.json'}, {out / 'REPORT.md'} and plots in {out}/")
    if errors.items:
        log(f"{len(errors.items)} experiment(s) failed; see {out / 'errors.log'}")
    log(f"make evaluate wall time: {wall_s:.1f} s ({wall_s / 60.0:.1f} min; target <= 10 min)")
    return metrics, (1 if errors.items else 0)


def n_ticks_hint(values: np.ndarray) -> int:  # pragma: no cover - tiny helper for logs
    return int(np.size(values))
