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
from dataclasses import dataclass, field
from pathlib import Path

from training.checkpoint import load_nominal
from ttutil.atomic import write_json_atomic
from ttutil.outpath import check_output_dir
from ttutil.words import counted
from twin.gap import GapConfig
from twin.sensitivity import markdown_table, write_text_atomic

from . import ablations
from .config import CONDITIONS, SECTIONS, EvalConfig, reduced_cuts
from .io_util import machine_description
from .plots import plot_generalization, plot_generalization_grid, plot_tracking
from .pool import ErrorLog, Pending, TaskPool
from .records import (
    ErrorSourceRun,
    Failure,
    GapFree,
    Meta,
    Metrics,
    ResidualOff,
    Sensitivity,
    TrackingErrors,
    Unavailable,
)
from .report import write_report
from .tasks import TASKS, TaskStatus
from .transport import leg_paths, regression_paths

__all__ = ["SECTIONS", "run_evaluation"]

_TITLES = {c.name: c.label for c in CONDITIONS}


def _nan(x) -> float:
    return x or float("nan")


@dataclass
class _Jobs:
    """Every task of one evaluation, submitted longest first."""

    legs: list[tuple[Path, Pending]] = field(default_factory=list)
    regression: list[tuple[Path, Pending]] = field(default_factory=list)
    residual_off: tuple[Path, Pending] | None = None
    residual_on: Pending | None = None  # only when the transport legs are not part of this call
    variants: list[tuple[str, Pending]] = field(default_factory=list)
    shipped: Pending | None = None
    tracking: list[tuple[tuple[str, str], Pending]] = field(default_factory=list)
    error_sources: list[tuple[tuple[str, str, str], Pending]] = field(default_factory=list)
    # the gap-free companion (EvalConfig.gap_free_companion) and the gap-effect ablation (EvalConfig.gap_ablation)
    gap_free_tracking: list[tuple[tuple[str, str], Pending]] = field(default_factory=list)
    gap_free_generalization: list[tuple[str, Pending]] = field(default_factory=list)
    gap_effects: list[tuple[tuple[str, str, str], Pending]] = field(default_factory=list)
    sensitivity: Pending | None = None
    generalization: list[tuple[str, Pending]] = field(default_factory=list)


@dataclass
class _Evaluation:
    model_dir: Path
    out: Path
    cfg: EvalConfig
    sections: tuple[str, ...]
    log: Callable[[str], None]
    pool: TaskPool
    errors: ErrorLog
    metrics: Metrics = field(default_factory=Metrics)

    def task(self, name: str, /, **kwargs) -> Pending:
        return self.pool.submit(TASKS.load(name, **kwargs))

    def leg(self, path: Path, cfg: EvalConfig, **kwargs) -> Pending:
        return self.task(
            "transport", leg_path=str(path), model_dir=str(self.model_dir), out=str(self.out), cfg=cfg, **kwargs
        )

    # ---- submit ---------------------------------------------------------------------------------
    def submit(self) -> _Jobs:
        cfg, md, jobs = self.cfg, str(self.model_dir), _Jobs()
        if "transport" in self.sections:
            jobs.legs = [(p, self.leg(p, cfg)) for p in leg_paths(cfg)]
            if not jobs.legs:
                self.metrics.transport = self.errors.add(
                    "transport", f"FileNotFoundError: no transport scenarios match {cfg.legs_glob}"
                )
            quiet = dataclasses.replace(cfg, rerun=False)
            jobs.regression = [(p, self.leg(p, quiet)) for p in regression_paths(cfg)]
        if "ablations" in self.sections and cfg.ablations:
            self._submit_ablations(jobs)
        if "tracking" in self.sections:
            jobs.tracking = [
                ((tr, kind), self.task("tracking", trailer=tr, kind=kind, model_dir=md, cfg=cfg))
                for tr in cfg.tracking_trailers
                for kind in cfg.tracking_models
            ]
            # the robot's error sources in tracking: each group off, all off, compensation off (all on =
            # the tracking run itself)
            if cfg.errors.enabled:
                jobs.error_sources = [
                    ((tr, kind, name), self.task("tracking", trailer=tr, kind=kind, model_dir=md, cfg=vcfg))
                    for tr, kind in cfg.error_ablation
                    for name, vcfg in ablations.error_source_variants(cfg)
                ]
        if "sensitivity" in self.sections:
            jobs.sensitivity = self.task("sensitivity", cfg=cfg)
        if "generalization" in self.sections:
            jobs.generalization = [
                (c, self.task("generalization", cond_name=c, model_dir=md, cfg=cfg)) for c in cfg.conditions
            ]
        self._submit_gap(jobs)
        return jobs

    def _submit_gap(self, jobs: _Jobs) -> None:
        """The gap-free companion of tracking and generalization, and the gap-effect ablation of tracking."""
        cfg, md = self.cfg, str(self.model_dir)
        if cfg.gap.is_none:
            return
        if cfg.gap_free_companion:
            free = dataclasses.replace(cfg, gap=GapConfig())
            if "tracking" in self.sections:
                jobs.gap_free_tracking = [
                    ((tr, kind), self.task("tracking", trailer=tr, kind=kind, model_dir=md, cfg=free))
                    for tr in cfg.tracking_trailers
                    for kind in cfg.tracking_models
                ]
            if "generalization" in self.sections:
                jobs.gap_free_generalization = [
                    (c, self.task("generalization", cond_name=c, model_dir=md, cfg=free)) for c in cfg.conditions
                ]
        if "tracking" in self.sections:
            jobs.gap_effects = [
                ((tr, kind, f"no_{e}"), self.task("tracking", trailer=tr, kind=kind, model_dir=md, cfg=vcfg))
                for tr, kind in cfg.gap_ablation
                for e, vcfg in ablations.gap_effect_variants(cfg, tr)
            ]

    def _submit_ablations(self, jobs: _Jobs) -> None:
        cfg, abl = self.cfg, self.metrics.ablations
        try:
            off_leg = ablations.residual_leg(cfg)
            quiet = dataclasses.replace(cfg, rerun=False)
            jobs.residual_off = (off_leg, self.leg(off_leg, quiet, residual=False, tag="_residual_off"))
            # the "on" run is the transport leg itself; run it here when transport is not part of this call
            if "transport" not in self.sections:
                jobs.residual_on = self.leg(off_leg, quiet, residual=True, tag="_residual_on")
        except Exception as exc:  # noqa: BLE001
            abl["residual_off"] = self.errors.add("ablations/residual_off", f"{type(exc).__name__}: {exc}")
        reuse = ablations.from_checkpoint(self.model_dir)
        if reuse is not None:
            abl.update(reuse)
            return
        jobs.variants = [
            (name, self.task("ablation_variant", name=name, overrides=ov, out=str(self.out), cfg=cfg))
            for name, ov in ablations.VARIANTS
        ]
        jobs.shipped = self.task("ablation_shipped", model_dir=str(self.model_dir), cfg=cfg)

    # ---- collect --------------------------------------------------------------------------------
    def collect(self, jobs: _Jobs) -> None:
        self._generalization(jobs.generalization)
        self._tracking(jobs.tracking)
        self._error_sources(jobs.error_sources)
        self._gap_free(jobs)
        self._gap_effects(jobs.gap_effects)
        self._legs(jobs.legs, "transport", "[3/5] transport legs (nav.loop.run_scenario)")
        self._legs(
            jobs.regression,
            "regression",
            "[3b] navigation regression courses (nav.loop.run_scenario, error sources on)",
        )
        if "ablations" in self.sections and self.cfg.ablations:
            self._ablations(jobs)
        if jobs.sensitivity is not None:
            self._sensitivity(jobs.sensitivity)

    def _generalization(self, jobs: list[tuple[str, Pending]]) -> None:
        if jobs:
            self.log("[1/5] generalization (open-loop turn course, online residual)")
        gen, n_c_curves = self.metrics.generalization, {}
        for name, pending in jobs:
            r = self.pool.result(pending)
            if r.status is TaskStatus.UNAVAILABLE:  # a condition this twin cannot build yet: not a failure
                gen[name] = Unavailable(r.error)
                self.log(f"  generalization {name}: not available in this twin ({r.error})")
                continue
            if not r.ok:
                gen[name] = self.errors.failed(f"generalization/{name}", r)
                self.log(f"  generalization {name}: FAILED {r.error}")
                continue
            run, curves = r.value, r.value.curves()
            gen[name] = curves
            n_c_curves[name] = run.n_c_curves(self.cfg.n_c_ablation)
            self.metrics.details["generalization"][name] = run.details
            plot_generalization(curves.to_json(), _TITLES[name], self.out / f"generalization_{name}.png", self.cfg.n_c)
            nom, wei = curves.nominal, curves.weighted
            self.log(
                f"  {name}: {run.details.ticks} ticks, s_e=1 {100 * run.details.s_e_fraction:.0f} %, RMSE k=1/15/30 "
                f"nominal {nom[0]:.3f}/{nom[14]:.3f}/{nom[-1]:.3f}, "
                f"weighted {wei[0]:.3f}/{wei[14]:.3f}/{wei[-1]:.3f} rad/s"
            )
        ok = {k: v.to_json() for k, v in gen.items() if not isinstance(v, (Failure, Unavailable))}
        if ok:
            plot_generalization_grid(ok, _TITLES, self.out / "generalization.png", self.cfg.n_c)
        if n_c_curves:
            self.metrics.ablations["n_c"] = n_c_curves

    def _tracking(self, jobs: list[tuple[tuple[str, str], Pending]]) -> None:
        if jobs:
            self.log("[2/5] tracking (figure-8, MPC tracking mode, nominal vs weighted)")
        paths: dict = {}
        refs: dict = {}
        for (tr, kind), pending in jobs:
            r = self.pool.result(pending)
            per_model = self.metrics.tracking.setdefault(tr, {})
            if not r.ok:
                per_model[kind] = self.errors.failed(f"tracking/{tr}/{kind}", r)
                self.log(f"  tracking {tr} {kind}: FAILED {r.error}")
                continue
            run = r.value
            per_model[kind] = run.errors
            self.metrics.details["tracking"][f"{tr}/{kind}"] = run.details
            paths.setdefault(tr, {})[kind] = run.trailer_xy
            refs[tr] = run.ref_xy
            e = run.errors
            self.log(
                f"  {tr} {kind}: mean {e.mean_m:.3f} m, std {e.std_m:.3f} m, max {e.max_m:.3f} m"
                f"{'' if run.details.completed else ' (INCOMPLETE)'}; MPC median {run.details.mpc_ms_median:.1f} ms"
            )
        for tr, ref in refs.items():
            plot_tracking(ref, paths[tr], f"figure-8 tracking, {tr}", self.out / f"tracking_{tr}.png")

    def _error_sources(self, jobs: list[tuple[tuple[str, str, str], Pending]]) -> None:
        if not jobs:
            return
        self.log("[2b] tracking with each error source off (twin.latency)")
        abl: dict[str, dict] = {}
        for (tr, kind, name), pending in jobs:
            r = self.pool.result(pending)
            key = f"{tr}/{kind}"
            runs = abl.setdefault(key, {})
            main = self.metrics.tracking.get(tr, {}).get(kind)
            if isinstance(main, TrackingErrors):
                done = self.metrics.details["tracking"].get(key)
                runs["all_on"] = ErrorSourceRun.of(main, done.completed if done is not None else None)
            if not r.ok:
                runs[name] = self.errors.failed(f"tracking_errors/{key}/{name}", r)
                self.log(f"  {key} {name}: FAILED {r.error}")
                continue
            runs[name] = ErrorSourceRun.of(r.value.errors, r.value.details.completed)
            self.log(
                f"  {key} {name}: mean {r.value.errors.mean_m:.3f} m, max {r.value.errors.max_m:.3f} m"
                f"{'' if r.value.details.completed else ' (INCOMPLETE)'}"
            )
        self.metrics.ablations["error_sources"] = abl

    def _gap_free(self, jobs: _Jobs) -> None:
        """metrics.json gap_free: the same tracking and generalization runs on the gap-free twin."""
        if not (jobs.gap_free_tracking or jobs.gap_free_generalization):
            return
        self.log("[2c] tracking and generalization on the gap-free twin (beside the gap profile's)")
        free, details = GapFree(), self.metrics.details.setdefault("gap_free", {"generalization": {}, "tracking": {}})
        self.metrics.gap_free = free
        for name, pending in jobs.gap_free_generalization:
            r = self.pool.result(pending)
            if r.status is TaskStatus.UNAVAILABLE:
                free.generalization[name] = Unavailable(r.error)
            elif not r.ok:
                free.generalization[name] = self.errors.failed(f"gap_free/generalization/{name}", r)
                self.log(f"  gap-free generalization {name}: FAILED {r.error}")
            else:
                free.generalization[name] = r.value.curves()
                details["generalization"][name] = r.value.details
                nom, unw = r.value.rmse["nominal"], r.value.rmse["unweighted"]
                self.log(
                    f"  gap-free {name}: RMSE k=1/15 nominal {nom[0]:.3f}/{nom[14]:.3f}, f+e {unw[0]:.3f}/{unw[14]:.3f}"
                )
        for (tr, kind), pending in jobs.gap_free_tracking:
            r = self.pool.result(pending)
            per_model = free.tracking.setdefault(tr, {})
            if not r.ok:
                per_model[kind] = self.errors.failed(f"gap_free/tracking/{tr}/{kind}", r)
                self.log(f"  gap-free tracking {tr} {kind}: FAILED {r.error}")
                continue
            per_model[kind] = r.value.errors
            details["tracking"][f"{tr}/{kind}"] = r.value.details
            e = r.value.errors
            self.log(f"  gap-free {tr} {kind}: mean {e.mean_m:.3f} m, std {e.std_m:.3f} m, max {e.max_m:.3f} m")

    def _gap_effects(self, jobs: list[tuple[tuple[str, str, str], Pending]]) -> None:
        """metrics.json ablations.gap_effects: the lap with each gap mechanism off, beside all on and gap-free."""
        if not jobs:
            return
        self.log("[2d] tracking with each gap mechanism off (twin.gap)")
        abl: dict[str, dict] = {}
        for (tr, kind, name), pending in jobs:
            key = f"{tr}/{kind}"
            runs = abl.setdefault(key, {})
            if "all_on" not in runs:
                for label, section, det in (
                    ("all_on", self.metrics.tracking, self.metrics.details["tracking"]),
                    (
                        "gap_free",
                        (self.metrics.gap_free or GapFree()).tracking,
                        self.metrics.details.get("gap_free", {}).get("tracking", {}),
                    ),
                ):
                    e = section.get(tr, {}).get(kind)
                    if isinstance(e, TrackingErrors):
                        done = det.get(key)
                        runs[label] = ErrorSourceRun.of(e, done.completed if done is not None else None)
            r = self.pool.result(pending)
            if not r.ok:
                runs[name] = self.errors.failed(f"gap_effects/{key}/{name}", r)
                self.log(f"  {key} {name}: FAILED {r.error}")
                continue
            runs[name] = ErrorSourceRun.of(r.value.errors, r.value.details.completed)
            self.log(f"  {key} {name}: mean {r.value.errors.mean_m:.3f} m, max {r.value.errors.max_m:.3f} m")
        self.metrics.ablations["gap_effects"] = abl

    def _legs(self, jobs: list[tuple[Path, Pending]], where: str, title: str) -> None:
        if jobs:
            self.log(title)
        results = self.metrics.transport if where == "transport" else self.metrics.regression
        for p, pending in jobs:
            r = self.pool.result(pending)
            if not r.ok:
                res = {"scenario": p.stem} | self.errors.failed(f"{where}/{p.stem}", r).to_json()
                self.log(f"  {p.stem}: FAILED {res['error']}")
            else:
                res = r.value
                self.log(_leg_line(res, full=where == "transport"))
            assert isinstance(results, list)  # a transport Failure means no legs were submitted
            results.append(res)

    def _ablations(self, jobs: _Jobs) -> None:
        self.log("[4/5] ablations (loss, history, n_c, residual off)")
        abl = self.metrics.ablations
        variants = {}
        for name, pending in jobs.variants:
            r = self.pool.result(pending)
            variants[name] = r.value if r.ok else self.errors.failed(f"ablations/{name}", r).to_json()
            y = r.value["rmse_omega"] if r.ok else None
            self.log(
                f"  {name}: "
                + (f"test RMSE k=1 {y[0]:.4f}, k=30 {y[-1]:.4f} rad/s" if y is not None else f"FAILED {r.error}")
            )
        if jobs.shipped is not None:
            r = self.pool.result(jobs.shipped)
            shipped = r.value if r.ok else self.errors.failed("ablations/shipped", r).to_json()
            abl.update(ablations.assemble(variants, shipped))
        else:
            self.log(f"  loss / history: reused from {abl.get('source')}")
        if jobs.residual_off is not None:
            self._residual_off(*jobs.residual_off, jobs.residual_on)

    def _residual_off(self, leg: Path, pending: Pending, pending_on: Pending | None) -> None:
        r = self.pool.result(pending)
        legs = self.metrics.transport if isinstance(self.metrics.transport, list) else []
        on = next((x for x in legs if x.get("scenario") and leg.stem.startswith(str(x.get("scenario")))), None)
        if pending_on is not None:
            r_on = self.pool.result(pending_on)
            on = r_on.value if r_on.ok else self.errors.failed("ablations/residual_on", r_on).to_json()
        off = r.value if r.ok else self.errors.failed("ablations/residual_off", r).to_json()
        self.metrics.ablations["residual_off"] = ResidualOff(
            leg.stem, on if on is not None else {"error": "leg not run with the residual on"}, off
        )
        self.log(
            f"  residual off on {leg.stem}: success on={(on or {}).get('success')} "
            f"off={r.value.get('success') if r.ok else 'FAILED'}"
        )

    def _sensitivity(self, pending: Pending) -> None:
        self.log("[5/5] payload sensitivity of the twin (twin.sensitivity)")
        r = self.pool.result(pending)
        if not r.ok:
            self.metrics.sensitivity = self.errors.failed("sensitivity", r)
            self.log(f"  payload sensitivity: FAILED {r.error}")
            return
        heavy, light = self.cfg.sensitivity_heavy_kg, self.cfg.sensitivity_light_kg
        self.metrics.sensitivity = Sensitivity(heavy, light, r.value)
        write_json_atomic(self.out / "payload_sensitivity.json", self.metrics.sensitivity.to_json())
        write_text_atomic(str(self.out / "payload_sensitivity.md"), markdown_table(r.value, heavy, light))
        for tr, v in r.value.items():
            self.log(
                f"  {tr}: RMS hitch {v['rms_hitch_deg']:.2f} deg, yaw rate {v['rms_yaw_rate_rad_s']:.3f} rad/s "
                f"({heavy:g} vs {light:g} kg)"
            )

    # ---- write ----------------------------------------------------------------------------------
    def write(self, wall_s: float, cuts: list[str], eval_config: dict) -> tuple[dict, int]:
        cfg, out = self.cfg, self.out
        self.metrics.meta = Meta(
            model=str(self.model_dir),
            reduced=cfg.reduced,
            reduced_cuts=cuts,
            legs_time_limit_s=cfg.legs_time_limit_s,
            machine=machine_description(),
            workers=self.pool.workers,
            wall_s=wall_s,
            date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            truth=cfg.truth,
            details=self.metrics.details,
            errors=self.errors.lines(),
            gap=cfg.gap.name,
        )
        metrics = self.metrics.to_json()
        write_json_atomic(out / "eval_config.json", eval_config)  # with the metrics it produced
        write_json_atomic(out / "metrics.json", metrics)
        write_report(metrics, out, cfg.n_c, metrics["meta"])
        self.errors.flush()
        self.log(f"wrote {out / 'metrics.json'}, {out / 'REPORT.md'} and plots in {out}/")
        if self.errors.items:
            self.log(f"{counted(len(self.errors.items), 'task')} failed; see {out / 'errors.log'}")
        if cfg.reduced:
            self.log(
                f"reduced evaluation wall time: {wall_s:.1f} s (a pipeline check; make evaluate runs the full one)"
            )
        else:
            self.log(f"make evaluate wall time: {wall_s:.1f} s ({wall_s / 60.0:.1f} min; target <= 10 min)")
        return metrics, (1 if self.errors.items else 0)


def _leg_line(r: dict, full: bool) -> str:
    """One log line of a transport leg (full) or a regression course."""
    head = f"  {r.get('scenario')}: success={r.get('success')} collision={r.get('collision')} "
    if not full:
        return head + f"({r.get('failure_reason') or 'ok'}) time {_nan(r.get('time_s')):.1f} s"
    return head + (
        f"jackknife={r.get('jackknife')} time {_nan(r.get('time_s')):.1f} s, clearance "
        f"{_nan(r.get('min_clearance_m')):.2f} m, goal error {_nan(r.get('goal_error_m')):.2f} m "
        f"({r.get('failure_reason') or 'ok'})"
    )


def run_evaluation(
    model_dir: str | Path,
    out_dir: str | Path,
    cfg: EvalConfig,
    sections: tuple[str, ...] = SECTIONS,
    log: Callable[[str], None] = print,
    workers: int = 1,
) -> tuple[dict, int]:
    """Run the experiments; returns (metrics, exit code). ``model_dir`` is validated first."""
    t_start = time.perf_counter()
    model_dir, out = Path(model_dir), Path(out_dir)
    load_nominal(model_dir)  # CheckpointError (one line) before anything is written
    check_output_dir(out, ("metrics.json", "eval_config.json", "REPORT.md"))  # before any work
    out.mkdir(parents=True, exist_ok=True)
    cuts = reduced_cuts(cfg) if cfg.reduced else []
    if cfg.reduced:
        log(f"REDUCED evaluation (a pipeline check, not the paper's numbers); cut: {'; '.join(cuts)}")
    eval_config = {"model": str(model_dir), "sections": list(sections), "workers": workers} | cfg.to_dict()
    pool = TaskPool(workers)
    ev = _Evaluation(model_dir, out, cfg, sections, log, pool, ErrorLog(out / "errors.log"))
    with pool.running():
        ev.collect(ev.submit())
    return ev.write(time.perf_counter() - t_start, cuts, eval_config)
