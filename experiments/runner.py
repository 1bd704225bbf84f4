"""Orchestration of ``make evaluate``: run the experiments, plot, write metrics.json and REPORT.md.

The experiments are independent tasks (:mod:`experiments.tasks`); with ``workers > 1`` they
run in a process pool (longest first), otherwise in this process. Each task is isolated: if one
fails (a missing component, a solver error) its entry in ``metrics.json`` becomes
``{"error": "<one line>"}``, the traceback goes to ``errors.log``, the rest still runs, and the
command exits non-zero at the end.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ttutil.atomic import write_json_atomic
from ttutil.outpath import check_output_dir
from ttutil.words import counted

from . import tasks
from .config import CONDITIONS, EvalConfig, reduced_cuts
from .io_util import machine_description

SECTIONS: tuple[str, ...] = ("generalization", "tracking", "transport", "ablations", "sensitivity")


class _Errors:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.items: list[str] = []

    def add(self, where: str, line: str, tb: str) -> dict:
        self.items.append(f"[{where}] {line}\n{tb}")
        return {"error": line}

    def flush(self) -> None:
        if self.items:
            self.path.write_text("\n".join(self.items))
        elif self.path.exists():
            self.path.unlink()


class _Pool:
    """Submit tasks by name; ``workers == 1`` runs them inline (same code path, no processes)."""

    def __init__(self, workers: int) -> None:
        self.workers = max(1, int(workers))
        self.ex = None
        if self.workers > 1:
            import multiprocessing as mp

            self.ex = ProcessPoolExecutor(
                self.workers, mp_context=mp.get_context("spawn"), initializer=tasks.init_worker
            )

    def submit(self, fn_name: str, *args) -> Future | tuple:
        if self.ex is None:
            return tasks.call(fn_name, *args)
        from ttutil.shutdown import spawning_workers

        with spawning_workers():  # submit may spawn a worker: a signal is raised once it is started
            return self.ex.submit(tasks.call, fn_name, *args)

    @staticmethod
    def result(f) -> tuple[str, Any, str]:
        return f.result() if isinstance(f, Future) else f

    def close(self) -> None:
        if self.ex is not None:
            self.ex.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """Interrupted (SIGINT/SIGTERM): stop the workers now instead of waiting for their tasks.
        SIGTERM takes each worker's own clean path (a nav run in it aborts its bag)."""
        if self.ex is None:
            return
        procs = list(getattr(self.ex, "_processes", {}).values())
        for p in procs:
            if p.is_alive():
                p.terminate()
        self.ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=30)


def run_evaluation(
    model_dir: str | Path,
    out_dir: str | Path,
    cfg: EvalConfig,
    sections: tuple[str, ...] = SECTIONS,
    log: Callable[[str], None] = print,
    workers: int = 1,
) -> tuple[dict, int]:
    """Run the experiments; returns (metrics, exit code). ``model_dir`` is validated first."""
    from training.checkpoint import load_nominal

    from .plots import plot_generalization, plot_generalization_grid, plot_tracking
    from .report import write_report
    from .transport import leg_paths, regression_paths

    t_start = time.perf_counter()
    model_dir = Path(model_dir)
    load_nominal(model_dir)  # CheckpointError (one line) before anything is written
    out = Path(out_dir)
    check_output_dir(out, ("metrics.json", "eval_config.json", "REPORT.md"))  # before any work
    out.mkdir(parents=True, exist_ok=True)
    errors = _Errors(out / "errors.log")
    cuts = reduced_cuts(cfg) if cfg.reduced else []
    if cfg.reduced:
        log(f"REDUCED evaluation (a pipeline check, not the paper's numbers); cut: {'; '.join(cuts)}")
    eval_config = {"model": str(model_dir), "sections": list(sections), "workers": workers} | cfg.to_dict()
    md, od = str(model_dir), str(out)
    by_name = {c.name: c for c in CONDITIONS}

    metrics: dict = {"generalization": {}, "tracking": {}, "transport": [], "ablations": {}, "regression": []}
    extras: dict = {"generalization": {}, "tracking": {}}
    pool = _Pool(workers)
    try:
        # ---- submit, longest first --------------------------------------------------------------
        legs = leg_paths(cfg) if "transport" in sections else []
        if "transport" in sections and not legs:
            metrics["transport"] = errors.add(
                "transport", f"FileNotFoundError: no transport scenarios match {cfg.legs_glob}", ""
            )
        f_legs = [(p, pool.submit("transport", str(p), md, od, cfg)) for p in legs]
        regs = regression_paths(cfg) if "transport" in sections else []
        f_regs = [(p, pool.submit("transport", str(p), md, od, dataclasses.replace(cfg, rerun=False))) for p in regs]
        do_ablate = "ablations" in sections and cfg.ablations
        f_var: list = []
        f_off = f_ship = f_on = None
        if do_ablate:
            from .ablations import VARIANTS, residual_leg

            try:
                off_leg = residual_leg(cfg)
                quiet = dataclasses.replace(cfg, rerun=False)
                f_off = (off_leg, pool.submit("transport", str(off_leg), md, od, quiet, False, "_residual_off"))
                # the "on" run is the transport leg itself; run it here when transport is not part of this call
                f_on = (
                    None
                    if "transport" in sections
                    else pool.submit("transport", str(off_leg), md, od, quiet, True, "_residual_on")
                )
            except Exception as exc:  # noqa: BLE001
                metrics["ablations"]["residual_off"] = errors.add(
                    "ablations/residual_off", f"{type(exc).__name__}: {exc}", ""
                )
            from .ablations import from_checkpoint

            reuse = from_checkpoint(model_dir)
            if reuse is not None:
                metrics["ablations"].update(reuse)
            else:
                f_var = [(name, pool.submit("ablation_variant", name, ov, md, cfg, od)) for name, ov in VARIANTS]
                f_ship = pool.submit("ablation_shipped", md, cfg)
        f_track = [
            ((tr, kind), pool.submit("tracking", tr, kind, md, cfg))
            for tr in (cfg.tracking_trailers if "tracking" in sections else ())
            for kind in cfg.tracking_models
        ]
        # the robot's error sources in tracking: each group off, all off, compensation off (all on =
        # the tracking run itself)
        f_err: list = []
        if "tracking" in sections and cfg.errors.enabled:
            from .ablations import error_source_variants

            f_err = [
                ((tr, kind, name), pool.submit("tracking", tr, kind, md, vcfg))
                for tr, kind in cfg.error_ablation
                for name, vcfg in error_source_variants(cfg)
            ]
        f_sens = pool.submit("sensitivity", cfg) if "sensitivity" in sections else None
        f_gen = [
            (c, pool.submit("generalization", c, md, cfg))
            for c in (cfg.conditions if "generalization" in sections else ())
        ]

        # ---- collect ----------------------------------------------------------------------------
        if f_gen:
            log("[1/5] generalization (open-loop turn course, online residual)")
        nc_curves: dict = {}
        for name, f in f_gen:
            st, run, tb = pool.result(f)
            if st != "ok" and run.startswith("ConditionUnavailable"):
                # a condition this twin cannot build yet (asset / field missing): reported, not a failure
                metrics["generalization"][name] = {"unavailable": run.split(": ", 1)[-1]}
                log(f"  generalization {name}: not available in this twin ({run.split(': ', 1)[-1]})")
                continue
            if st != "ok":
                metrics["generalization"][name] = errors.add(f"generalization/{name}", run, tb)
                log(f"  generalization {name}: FAILED {run}")
                continue
            from .generalization import summarize

            cond = by_name[name]
            curves = summarize(run, cfg.n_c)
            metrics["generalization"][name] = curves
            nc_curves[name] = {str(n): run.rmse[f"weighted_nc{n}"] for n in cfg.n_c_ablation} | {
                "unweighted": run.rmse["unweighted"]
            }
            extras["generalization"][name] = run.extras
            plot_generalization(curves, cond.label, out / f"generalization_{name}.png", cfg.n_c)
            log(
                f"  {name}: {run.extras['ticks']} ticks, s_e=1 {100 * run.extras['s_e_fraction']:.0f} %, RMSE "
                "k=1/15/30 "
                f"nominal {curves['nominal'][0]:.3f}/{curves['nominal'][14]:.3f}/{curves['nominal'][-1]:.3f}, "
                f"weighted {curves['weighted'][0]:.3f}/{curves['weighted'][14]:.3f}/{curves['weighted'][-1]:.3f} rad/s"
            )
        ok = {k: v for k, v in metrics["generalization"].items() if "nominal" in v}
        if ok:
            plot_generalization_grid(ok, {c.name: c.label for c in CONDITIONS}, out / "generalization.png", cfg.n_c)
        if nc_curves:
            metrics["ablations"]["n_c"] = nc_curves

        if f_track:
            log("[2/5] tracking (figure-8, MPC tracking mode, nominal vs weighted)")
        paths: dict = {}
        refs: dict = {}
        for (tr, kind), f in f_track:
            st, run, tb = pool.result(f)
            metrics["tracking"].setdefault(tr, {})
            if st != "ok":
                metrics["tracking"][tr][kind] = errors.add(f"tracking/{tr}/{kind}", run, tb)
                log(f"  tracking {tr} {kind}: FAILED {run}")
                continue
            metrics["tracking"][tr][kind] = run.errors
            extras["tracking"][f"{tr}/{kind}"] = run.extras
            paths.setdefault(tr, {})[kind] = run.trailer_xy
            refs[tr] = run.ref_xy
            log(
                f"  {tr} {kind}: mean {run.errors['mean_m']:.3f} m, std {run.errors['std_m']:.3f} m, max "
                f"{run.errors['max_m']:.3f} m"
                f"{'' if run.extras['completed'] else ' (INCOMPLETE)'}; MPC median {run.extras['mpc_ms_median']:.1f} ms"
            )
        for tr, ref in refs.items():
            plot_tracking(ref, paths[tr], f"figure-8 tracking, {tr}", out / f"tracking_{tr}.png")
        if f_err:
            log("[2b] tracking with each error source off (twin.latency)")
            abl: dict = {}
            for (tr, kind, name), f in f_err:
                st, run, tb = pool.result(f)
                key = f"{tr}/{kind}"
                abl.setdefault(key, {})
                main = metrics["tracking"].get(tr, {}).get(kind)
                if isinstance(main, dict) and "mean_m" in main:
                    abl[key]["all_on"] = main | {"completed": extras["tracking"].get(key, {}).get("completed")}
                if st != "ok":
                    abl[key][name] = errors.add(f"tracking_errors/{key}/{name}", run, tb)
                    log(f"  {key} {name}: FAILED {run}")
                    continue
                abl[key][name] = run.errors | {"completed": run.extras["completed"]}
                log(
                    f"  {key} {name}: mean {run.errors['mean_m']:.3f} m, max {run.errors['max_m']:.3f} m"
                    f"{'' if run.extras['completed'] else ' (INCOMPLETE)'}"
                )
            metrics["ablations"]["error_sources"] = abl

        if f_legs:
            log("[3/5] transport legs (nav.loop.run_scenario)")
        for p, f in f_legs:
            st, r, tb = pool.result(f)
            if st != "ok":
                r = {"scenario": p.stem} | errors.add(f"transport/{p.stem}", r, tb)
                log(f"  {p.stem}: FAILED {r['error']}")
            else:
                log(
                    f"  {r.get('scenario')}: success={r.get('success')} collision={r.get('collision')} "
                    f"jackknife={r.get('jackknife')} "
                    f"time {r.get('time_s') or float('nan'):.1f} s, clearance "
                    f"{r.get('min_clearance_m') or float('nan'):.2f} m, "
                    f"goal error {r.get('goal_error_m') or float('nan'):.2f} m ({r.get('failure_reason') or 'ok'})"
                )
            metrics["transport"].append(r)
        if f_regs:
            log("[3b] navigation regression courses (nav.loop.run_scenario, error sources on)")
        for p, f in f_regs:
            st, r, tb = pool.result(f)
            if st != "ok":
                r = {"scenario": p.stem} | errors.add(f"regression/{p.stem}", r, tb)
                log(f"  {p.stem}: FAILED {r['error']}")
            else:
                log(
                    f"  {r.get('scenario')}: success={r.get('success')} collision={r.get('collision')} "
                    f"({r.get('failure_reason') or 'ok'}) time {r.get('time_s') or float('nan'):.1f} s"
                )
            metrics["regression"].append(r)

        if do_ablate:
            log("[4/5] ablations (loss, history, n_c, residual off)")
            from .ablations import assemble

            variants = {}
            for name, f in f_var:
                st, r, tb = pool.result(f)
                variants[name] = r if st == "ok" else errors.add(f"ablations/{name}", r, tb)
                log(
                    f"  {name}: "
                    + (
                        f"test RMSE k=1 {r['rmse_omega'][0]:.4f}, k=30 {r['rmse_omega'][-1]:.4f} rad/s"
                        if st == "ok"
                        else f"FAILED {r}"
                    )
                )
            if f_ship is not None:
                st, r, tb = pool.result(f_ship)
                shipped = r if st == "ok" else errors.add("ablations/shipped", r, tb)
                metrics["ablations"].update(assemble(variants, shipped))
            else:
                log(f"  loss / history: reused from {metrics['ablations'].get('source')}")
            if f_off is not None:
                leg, f = f_off
                st, r, tb = pool.result(f)
                on = next(
                    (
                        x
                        for x in metrics["transport"]
                        if isinstance(x, dict) and x.get("scenario") and leg.stem.startswith(str(x.get("scenario")))
                    ),
                    None,
                )
                if f_on is not None:
                    st_on, r_on, tb_on = pool.result(f_on)
                    on = r_on if st_on == "ok" else errors.add("ablations/residual_on", r_on, tb_on)
                metrics["ablations"]["residual_off"] = {
                    "leg": leg.stem,
                    "on": on if on is not None else {"error": "leg not run with the residual on"},
                    "off": r if st == "ok" else errors.add("ablations/residual_off", r, tb),
                }
                log(
                    f"  residual off on {leg.stem}: success on={(on or {}).get('success')} "
                    f"off={r.get('success') if st == 'ok' else 'FAILED'}"
                )
        if f_sens is not None:
            log("[5/5] payload sensitivity of the twin (twin.sensitivity)")
            st, r, tb = pool.result(f_sens)
            if st != "ok":
                metrics["sensitivity"] = errors.add("sensitivity", r, tb)
                log(f"  payload sensitivity: FAILED {r}")
            else:
                from twin.sensitivity import markdown_table, write_text_atomic

                metrics["sensitivity"] = {
                    "heavy_kg": cfg.sensitivity_heavy_kg,
                    "light_kg": cfg.sensitivity_light_kg,
                    "trailers": r,
                }
                write_json_atomic(out / "payload_sensitivity.json", metrics["sensitivity"])
                write_text_atomic(
                    str(out / "payload_sensitivity.md"),
                    markdown_table(r, cfg.sensitivity_heavy_kg, cfg.sensitivity_light_kg),
                )
                for tr, v in r.items():
                    log(
                        f"  {tr}: RMS hitch {v['rms_hitch_deg']:.2f} deg, yaw rate {v['rms_yaw_rate_rad_s']:.3f} rad/s "
                        f"({cfg.sensitivity_heavy_kg:g} vs {cfg.sensitivity_light_kg:g} kg)"
                    )
    except BaseException:  # interrupted or crashed: no metrics.json / REPORT.md; earlier ones stay
        pool.terminate()
        raise
    pool.close()

    wall_s = time.perf_counter() - t_start
    metrics["meta"] = {
        "model": str(model_dir),
        "reduced": cfg.reduced,
        "reduced_cuts": cuts,
        "legs_time_limit_s": cfg.legs_time_limit_s,
        "machine": machine_description(),
        "workers": pool.workers,
        "wall_s": wall_s,
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "truth": cfg.truth,
        "details": extras,
        "errors": [e.split("\n", 1)[0] for e in errors.items],
    }
    write_json_atomic(out / "eval_config.json", eval_config)  # with the metrics it produced
    write_json_atomic(out / "metrics.json", metrics)
    write_report(metrics, out, cfg.n_c, metrics["meta"])
    errors.flush()
    log(f"wrote {out / 'metrics.json'}, {out / 'REPORT.md'} and plots in {out}/")
    if errors.items:
        log(f"{counted(len(errors.items), 'task')} failed; see {out / 'errors.log'}")
    if cfg.reduced:
        log(f"reduced evaluation wall time: {wall_s:.1f} s (a pipeline check; make evaluate runs the full one)")
    else:
        log(f"make evaluate wall time: {wall_s:.1f} s ({wall_s / 60.0:.1f} min; target <= 10 min)")
    return metrics, (1 if errors.items else 0)
