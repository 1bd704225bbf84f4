"""``reports/REPORT.md``: our numbers beside the paper's, the 'must show' checks, and a discussion
generated from the measured numbers (every claim in it is computed, never typed in).

One render function per section, each filling the templates of :mod:`experiments.report_text`
from ``metrics.json`` (as written, or as read back by ``--report-only``); the checks are the
typed records of :mod:`experiments.checks`, the discussion is :mod:`experiments.report_discussion`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.sensitivity import markdown_table

from . import report_text as R
from .checks import GeneralizationCheck, all_curves, generalization_checks, must_show_generalization
from .config import PAPER_TRACKING, PAPER_TRANSPORT_SUCCESS
from .records import Curves
from .report_discussion import discussion
from .report_gap import gap_effect_lines, gap_generalization_lines, gap_tracking_lines
from .report_text import fmt, one, render

__all__ = ["discussion", "generalization_checks", "must_show_generalization", "write_report"]

_STEPS_SHOWN = (1, 5, 10, 15, 20, 25, 30)
_CURVE_NAMES = ("nominal", "unweighted", "weighted", "adaptive")


def _details(metrics: dict, section: str) -> dict:
    return metrics.get("meta", {}).get("details", {}).get(section, {})


# ---- 1. generalization ---------------------------------------------------------------------------
def _gen_section(metrics: dict, n_c: int, lines: list[str]) -> None:
    gen = metrics.get("generalization", {})
    lines += render(R.GEN_TITLE)
    if "error" in gen:
        lines += render(R.NOT_RUN, error=gen["error"])
        return
    lines += [*render(R.GEN_INTRO, n_c=n_c), *_warmup_lines(metrics), ""]
    lines += ["| condition | model | " + " | ".join(f"k={k}" for k in _STEPS_SHOWN) + " |"]
    lines += ["|---|---|" + "---|" * len(_STEPS_SHOWN)]
    curves = all_curves(gen)
    for cond, entry in gen.items():
        if isinstance(entry, dict) and "unavailable" in entry:
            lines.append(one(R.GEN_UNAVAILABLE_ROW, cond=cond, reason=entry["unavailable"]))
        elif cond not in curves:
            error = entry.get("error", "?") if isinstance(entry, dict) else entry
            lines.append(one(R.GEN_ERROR_ROW, cond=cond, error=error))
        else:
            lines += _curve_rows(cond, curves[cond])
    lines += render(R.GEN_CHECKS_HEAD)
    lines += [_check_row(cond, c) for cond, c in generalization_checks(gen, n_c).items()]
    lines += render(R.GEN_FIGURE)
    lines += _must_show_lines(gen, _details(metrics, "generalization"))
    lines += gap_generalization_lines(metrics, n_c)


def _curve_rows(cond: str, cv: Curves) -> list[str]:
    rows = []
    for model in _CURVE_NAMES:
        y = getattr(cv, model)
        if y is None:
            continue
        cells = " | ".join(fmt(y[k - 1]) if k <= len(y) else "" for k in _STEPS_SHOWN)
        rows.append(one(R.GEN_CURVE_ROW, cond=cond, model=model, cells=cells))
    return rows


def _check_row(cond: str, c: GeneralizationCheck) -> str:
    wl = "yes" if c.weighted_le_nominal else one(R.GEN_WORSE_STEPS, steps=R.ranges(c.weighted_worse_steps))
    return one(
        R.GEN_CHECKS_ROW,
        cond=cond,
        wl=wl,
        excess=fmt(c.weighted_max_excess_pct, 2),
        beats=R.yes_no(c.unweighted_beats_nominal_step1),
        crossover=c.crossover_step if c.crossover_step is not None else R.GEN_NO_CROSSOVER,
        gain=fmt(c.gain_step1_pct, 1),
    )


def _warmup_lines(metrics: dict) -> list[str]:
    """The scoring window of the generalization runs, and the full-course numbers beside it."""
    details = _details(metrics, "generalization")
    runs = {c: d for c, d in details.items() if isinstance(d, dict) and "score_from_tick" in d}
    if not runs:
        return []
    out = render(R.GEN_WARMUP, start=next(iter(runs.values()))["score_from_tick"])
    for c, d in runs.items():
        full = d.get("rmse_full_course_k1_kN", {})
        cells = " | ".join(f"{fmt(full[m][0])} / {fmt(full[m][1])}" if m in full else "n/a" for m in _CURVE_NAMES)
        out.append(one(R.GEN_WARMUP_ROW, cond=c, cells=cells))
    return out


def _must_show_lines(gen: dict, details: dict) -> list[str]:
    ms = must_show_generalization(gen, details)
    if not ms:
        return []
    nz: dict = next((d["noise"] for d in details.values() if isinstance(d, dict) and d.get("noise")), {})
    lines = render(R.MUST_SHOW_HEAD, block=nz.get("block_ticks", "?"), reps=nz.get("reps", "?"))
    for cond, r in ms.items():
        wl = r.weighted_le_nominal_noise
        wl_s = (
            "n/a"
            if wl is None
            else ("yes" if wl else one(R.MUST_SHOW_WORSE, steps=R.ranges(r.weighted_worse_steps_noise or [])))
        )
        d, sd = r.fe_minus_f_k1_5, r.fe_minus_f_sd_k1_5
        zs = f"{fmt(-d[0] / sd[0], 1)}, {fmt(-d[4] / sd[4], 1)}" if d and sd and sd[0] > 0 and sd[4] > 0 else "n/a"
        fe = r.fe_beats_f_k1_5
        lines.append(
            one(
                R.MUST_SHOW_ROW,
                cond=cond,
                wl=wl_s,
                wz=fmt(r.weighted_minus_nominal_max_z, 1),
                ratio=fmt(r.adaptive_ratio_max, 3),
                argmax=r.adaptive_ratio_argmax_k,
                le105=R.yes_no(r.adaptive_le_105),
                fe="n/a" if fe is None else R.yes_no(fe),
                zs=zs,
            )
        )
    for cond, entry in gen.items():
        if isinstance(entry, dict) and "unavailable" in entry:
            lines.append(one(R.MUST_SHOW_UNAVAILABLE_ROW, cond=cond, reason=entry["unavailable"]))
    return [*lines, ""]


# ---- 2. tracking ---------------------------------------------------------------------------------
def _track_section(metrics: dict, lines: list[str]) -> None:
    tr = metrics.get("tracking", {})
    lines += render(R.TRACK_TITLE)
    if "error" in tr:
        lines += render(R.NOT_RUN, error=tr["error"])
        return
    details = _details(metrics, "tracking")
    sources = {
        one(
            R.TRACK_SOURCES,
            errors="on" if d.get("errors_on") else "off",
            compensation="on" if d.get("latency_compensation") else "off",
        )
        for d in details.values()
    }
    lines += render(R.TRACK_INTRO, sources=", ".join(sorted(sources or {"n/a"})))
    for trailer in list(PAPER_TRACKING) + [t for t in tr if t not in PAPER_TRACKING]:
        per_model = tr.get(trailer, {"error": "not run"})
        if not isinstance(per_model, dict):
            continue
        for model in ("nominal", "weighted", "adaptive"):
            if model == "adaptive" and model not in per_model:
                continue
            ours = per_model if "error" in per_model else per_model.get(model, {"error": "not run"})
            lines.append(_track_row(trailer, model, ours, details.get(f"{trailer}/{model}", {})))
    lines.append("")
    lines += gap_tracking_lines(metrics)
    lines += gap_effect_lines(metrics)
    lines += _error_source_lines(metrics.get("ablations", {}).get("error_sources"))
    for trailer in tr:
        if isinstance(tr[trailer], dict) and "error" not in tr[trailer]:
            lines.append(one(R.TRACK_FIGURE, trailer=trailer))
    lines.append("")


def _track_row(trailer: str, model: str, ours: dict, d: dict) -> str:
    paper = PAPER_TRACKING.get(trailer, {}).get(model, {})
    cells = {
        "trailer": trailer,
        "model": model,
        "p_mean": fmt(paper.get("mean_m"), 2),
        "p_std": fmt(paper.get("std_m"), 2),
        "p_max": fmt(paper.get("max_m"), 2),
    }
    if "error" in ours:
        return one(R.TRACK_ERROR_ROW, error=ours["error"], **cells)
    lap = "n/a"
    if d:
        pct = fmt(100 * d.get("progress_fraction", 0), 0)
        done = "done" if d.get("completed") else one(R.TRACK_NOT_FINISHED, pct=pct)
        lap = one(R.TRACK_LAP, done=done, time=fmt(d.get("lap_time_s"), 0), nominal=fmt(d.get("lap_time_nominal_s"), 0))
    pm, om = paper.get("mean_m"), ours.get("mean_m")
    ratio = fmt(om / pm, 2) if pm and isinstance(om, (int, float)) else "n/a"
    return one(
        R.TRACK_ROW,
        mean=fmt(ours.get("mean_m")),
        std=fmt(ours.get("std_m")),
        max=fmt(ours.get("max_m")),
        ratio=ratio,
        lap=lap,
        mpc=fmt(d.get("mpc_ms_median"), 1),
        **cells,
    )


def _error_source_lines(abl: object) -> list[str]:
    if not isinstance(abl, dict) or not abl:
        return []
    lines = render(R.ERRSRC_HEAD)
    for key, runs in abl.items():
        base = runs.get("all_on", {}).get("mean_m")
        for name, r in runs.items():
            if R.failed(r):
                lines.append(one(R.ERRSRC_ERROR_ROW, key=key, name=name, error=r["error"]))
                continue
            rel = f"{100.0 * (r['mean_m'] / base - 1.0):+.0f} %" if base else "n/a"
            lap = "done" if r.get("completed") else "NOT finished"
            lines.append(
                one(
                    R.ERRSRC_ROW,
                    key=key,
                    name=name,
                    mean=fmt(r.get("mean_m")),
                    max=fmt(r.get("max_m")),
                    rel=rel,
                    lap=lap,
                )
            )
    return [*lines, ""]


# ---- 3. transport and regression -----------------------------------------------------------------
def _delivered(r: dict) -> bool:
    return bool(r.get("success") and not r.get("collision") and not r.get("jackknife"))


def _transport_section(metrics: dict, lines: list[str]) -> None:
    legs = metrics.get("transport", [])
    lines += render(R.TRANSPORT_TITLE)
    if isinstance(legs, dict) and "error" in legs:
        lines += render(R.NOT_RUN, error=legs["error"])
        return
    ok = sum(1 for r in legs if _delivered(r))
    paper_ok, paper_n = PAPER_TRANSPORT_SUCCESS
    lines += render(R.TRANSPORT_TALLY, paper_ok=paper_ok, paper_n=paper_n, ok=ok, n=len(legs))
    meta = metrics.get("meta") or {}
    cut = meta.get("legs_time_limit_s") if meta.get("reduced") else None
    if cut is not None:
        lines += render(R.TRANSPORT_CUT, cut=f"{cut:g}")
    lines += render(R.TRANSPORT_HEAD)
    lines += [_leg_row(r) for r in legs]
    lines.append("")
    for r in legs:
        name = r.get("scenario")
        if name and not R.failed(r):
            lines.append(one(R.TRANSPORT_FIGURES, leg=name))
    lines.append("")


def _leg_row(r: dict) -> str:
    if R.failed(r):
        return one(R.TRANSPORT_ERROR_ROW, leg=r.get("scenario", "?"), error=r["error"])
    mpc = r.get("mpc_ms", {})
    return one(
        R.TRANSPORT_ROW,
        leg=r.get("scenario"),
        trailer=r.get("trailer"),
        payload=fmt(r.get("payload_kg"), 1),
        success=r.get("success"),
        collision=r.get("collision"),
        jackknife=r.get("jackknife"),
        clearance=fmt(r.get("min_clearance_m"), 2),
        time=fmt(r.get("time_s"), 1),
        goal=fmt(r.get("goal_error_m"), 2),
        path=fmt(r.get("path_length_m"), 1),
        mpc_median=fmt(mpc.get("median"), 1),
        mpc_p99=fmt(mpc.get("p99"), 1),
        s_e=fmt(r.get("residual_active_fraction"), 2),
    )


def _regression_section(metrics: dict, lines: list[str]) -> None:
    regs = metrics.get("regression", [])
    if not regs:
        return
    lines += render(R.REGRESSION_HEAD, ok=sum(1 for r in regs if _delivered(r)), n=len(regs))
    for r in regs:
        if R.failed(r):
            lines.append(one(R.REGRESSION_ERROR_ROW, course=r.get("scenario", "?"), error=r["error"]))
            continue
        lines.append(
            one(
                R.REGRESSION_ROW,
                course=r.get("scenario"),
                trailer=r.get("trailer"),
                payload=fmt(r.get("payload_kg"), 1),
                success=r.get("success"),
                collision=r.get("collision"),
                jackknife=r.get("jackknife"),
                failure=r.get("failure_reason") or "",
                clearance=fmt(r.get("min_clearance_m"), 2),
                time=fmt(r.get("time_s"), 1),
            )
        )
    lines.append("")


# ---- 4. ablations --------------------------------------------------------------------------------
def _ablation_section(metrics: dict, lines: list[str]) -> None:
    ab = metrics.get("ablations", {})
    lines += render(R.ABL_TITLE)
    if not ab:
        lines += render(R.ABL_NONE)
        return
    nc = ab.get("n_c")
    if isinstance(nc, dict) and "error" not in nc:
        names = list(next(iter(nc.values())).keys())
        lines += render(R.ABL_NC_HEAD, names=" | ".join(names), rule="---|" * len(names))
        for cond, curves in nc.items():
            lines.append(one(R.ABL_NC_ROW, cond=cond, cells=" | ".join(fmt(np.nanmean(v)) for v in curves.values())))
        lines.append("")
    for key, title in R.ABL_TRAINING_TITLES.items():
        blk = ab.get(key)
        if blk is not None:
            lines += _training_ablation_lines(title, blk)
    ro = ab.get("residual_off")
    if isinstance(ro, dict):
        lines += _residual_off_lines(ro)


def _training_ablation_lines(title: str, blk: dict) -> list[str]:
    lines = render(R.ABL_TRAINING_HEAD, title=title)
    if "error" in blk:
        return lines + render(R.ABL_NOT_RUN, error=blk["error"])
    lines += render(R.ABL_TRAINING_TABLE)
    for name, v in blk.items():
        if not isinstance(v, dict):
            continue
        if "error" in v:
            lines.append(one(R.ABL_TRAINING_ERROR_ROW, name=name, error=v["error"]))
            continue
        y = v.get("rmse_omega", [])
        lines.append(
            one(
                R.ABL_TRAINING_ROW,
                name=name,
                k1=fmt(y[0] if y else None),
                k10=fmt(y[9] if len(y) > 9 else None),
                k30=fmt(y[-1] if y else None),
                mean=fmt(np.mean(y) if y else None),
                note=v.get("note", ""),
            )
        )
    return [*lines, ""]


def _residual_off_lines(ro: dict) -> list[str]:
    lines = render(R.ABL_RESIDUAL_HEAD, leg=ro.get("leg", "?"))
    if R.failed(ro):
        return lines + render(R.ABL_NOT_RUN, error=ro["error"])
    lines += render(R.ABL_RESIDUAL_TABLE)
    for name, r in ro.items():
        if isinstance(r, dict) and not R.failed(r):
            lines.append(
                one(
                    R.ABL_RESIDUAL_ROW,
                    name=name,
                    success=r.get("success"),
                    collision=r.get("collision"),
                    clearance=fmt(r.get("min_clearance_m"), 2),
                    goal=fmt(r.get("goal_error_m"), 2),
                    time=fmt(r.get("time_s"), 1),
                )
            )
        elif isinstance(r, dict):
            lines.append(one(R.ABL_RESIDUAL_ERROR_ROW, name=name, error=r["error"]))
    return [*lines, ""]


# ---- 5. payload sensitivity ----------------------------------------------------------------------
def _sensitivity_section(metrics: dict, lines: list[str]) -> None:
    """Payload sensitivity of the twin (twin.sensitivity), before (recorded) and now (measured)."""
    sens = metrics.get("sensitivity")
    if not isinstance(sens, dict):
        return
    lines += render(R.SENS_TITLE)
    if "error" in sens:
        lines += render(R.NOT_RUN, error=sens["error"])
        return
    h, lt = float(sens["heavy_kg"]), float(sens["light_kg"])
    lines += render(R.SENS_INTRO, heavy=f"{h:g}", light=f"{lt:g}")
    lines += [*markdown_table(sens["trailers"], h, lt).rstrip("\n").split("\n"), ""]


# ---- the file ------------------------------------------------------------------------------------
def _header(header: dict) -> list[str]:
    lines = render(
        R.TITLE,
        model=header.get("model"),
        reduced=header.get("reduced"),
        machine=header.get("machine"),
        wall=fmt(header.get("wall_s"), 0),
        date=header.get("date"),
    )
    if header.get("reduced"):
        lines += render(R.REDUCED, cuts="; ".join(header.get("reduced_cuts") or ["(not recorded)"]))
    return lines + render(R.PREAMBLE)


def write_report(metrics: dict, out_dir: Path, n_c: int, header: dict) -> Path:
    lines = _header(header)
    _gen_section(metrics, n_c, lines)
    _track_section(metrics, lines)
    _transport_section(metrics, lines)
    _regression_section(metrics, lines)
    _ablation_section(metrics, lines)
    _sensitivity_section(metrics, lines)
    lines += render(R.DISCUSSION_TITLE)
    lines += [*(discussion(metrics, n_c) or [R.NOTHING_TO_COMPARE]), ""]
    path = Path(out_dir) / "REPORT.md"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    return path
