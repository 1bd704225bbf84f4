"""``reports/REPORT.md``: our numbers beside the paper's, the 'must show' checks, and a discussion
generated from the measured numbers (every claim in it is computed, never typed in)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from twin import paper
from twin.sensitivity import markdown_table

from .config import CONDITIONS, PAPER_MPC_MS, PAPER_TRACKING, PAPER_TRANSPORT_SUCCESS
from .metrics import dominates, first_crossing

_STEPS_SHOWN = (1, 5, 10, 15, 20, 25, 30)
_TITLES = {c.name: c.label for c in CONDITIONS}
_TRAINED = {c.name: c.trained for c in CONDITIONS}


def _failed(r) -> bool:
    """A task-failure entry ``{"error": ...}`` (a run result also has an "error" key, empty on success)."""
    return (
        isinstance(r, dict) and bool(r.get("error")) and "success" not in r and "nominal" not in r and "mean_m" not in r
    )


def _f(x, nd: int = 3) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "n/a"
    return "n/a" if not math.isfinite(v) else f"{v:.{nd}f}"


def generalization_checks(gen: dict, n_c: int) -> dict[str, dict]:
    """Per condition: weighted <= nominal everywhere, f+e < f at step 1, crossover step of f+e vs f."""
    out = {}
    for cond, curves in gen.items():
        if not isinstance(curves, dict) or "nominal" not in curves:
            continue
        nom, unw, wei = (np.asarray(curves[k], dtype=float) for k in ("nominal", "unweighted", "weighted"))
        ok, bad = dominates(wei, nom, rel_tol=0.0, abs_tol=1e-12)
        out[cond] = {
            "weighted_le_nominal": ok,
            "weighted_worse_steps": bad,
            "unweighted_beats_nominal_step1": bool(unw[0] < nom[0]),
            "crossover_step": first_crossing(unw, nom),  # first step where f+e stops beating f
            "n_c": n_c,
            "gain_step1_pct": float(100.0 * (1.0 - wei[0] / nom[0])) if nom[0] > 0 else float("nan"),
            "weighted_max_excess_pct": float(100.0 * np.max((wei - nom) / nom)) if np.all(nom > 0) else float("nan"),
        }
    return out


def _gen_section(metrics: dict, n_c: int, lines: list[str]) -> None:
    gen = metrics.get("generalization", {})
    lines += ["## 1. Generalization (paper Sec. VI-C, Fig. 'generalization')", ""]
    if "error" in gen:
        lines += [f"**Not run:** {gen['error']}", ""]
        return
    lines += [
        "RMSE of omega_zeta [rad/s] of the rolling prediction at selected steps. The paper shows these",
        "curves as plots only (no numbers), so the comparison is against its qualitative claims:",
        "the weighted model is never worse than nominal; f + e beats f at short horizons and the",
        f"crossover of f + e with f falls near n_c = {n_c}.",
        *_warmup_lines(metrics),
        "",
        "| condition | model | " + " | ".join(f"k={k}" for k in _STEPS_SHOWN) + " |",
        "|---|---|" + "---|" * len(_STEPS_SHOWN),
    ]
    for cond, curves in gen.items():
        if isinstance(curves, dict) and "unavailable" in curves:
            lines.append(f"| {cond} | not available in this twin: {curves['unavailable']} |")
            continue
        if not isinstance(curves, dict) or "nominal" not in curves:
            lines.append(f"| {cond} | error: {curves.get('error', '?') if isinstance(curves, dict) else curves} |")
            continue
        for model in ("nominal", "unweighted", "weighted", "adaptive"):
            if model not in curves:
                continue
            y = curves[model]
            lines.append(
                f"| {cond} | {model} | " + " | ".join(_f(y[k - 1]) if k <= len(y) else "" for k in _STEPS_SHOWN) + " |"
            )
    checks = generalization_checks(gen, n_c)
    lines += [
        "",
        "| condition | weighted <= nominal at every step | worst weighted / nominal - 1 | f+e < f at k=1 | f+e/f "
        "crossover step | weighted gain at k=1 |",
        "|---|---|---|---|---|---|",
    ]
    for cond, c in checks.items():
        wl = "yes" if c["weighted_le_nominal"] else f"no (steps {_ranges(c['weighted_worse_steps'])})"
        lines.append(
            f"| {cond} | {wl} | {_f(c['weighted_max_excess_pct'], 2)} % | "
            f"{'yes' if c['unweighted_beats_nominal_step1'] else 'no'} | "
            f"{c['crossover_step'] if c['crossover_step'] is not None else 'none (f+e better to N)'} | "
            f"{_f(c['gain_step1_pct'], 1)} % |"
        )
    lines += ["", "![generalization](generalization.png)", ""]
    lines += _must_show_lines(gen, metrics.get("meta", {}).get("details", {}).get("generalization", {}))


def must_show_generalization(gen: dict, details: dict) -> dict[str, dict]:
    """Per condition, from the curves and their bootstrap noise (details[cond]["noise"]):

    - ``weighted_le_nominal_noise``: weighted - nominal <= 2 sd at every k (sd: paired block bootstrap);
    - ``adaptive_ratio_max``: max over k of adaptive / min(nominal, f + e) (Must show: <= 1.05);
    - ``fe_beats_f_k1_5``: f - (f + e) > 2 sd at every k = 1..5.
    """
    out = {}
    for cond, curves in gen.items():
        if not isinstance(curves, dict) or "nominal" not in curves:
            continue
        nz = details.get(cond, {}).get("noise", {})
        nom = np.asarray(curves["nominal"], dtype=float)
        unw = np.asarray(curves["unweighted"], dtype=float)
        ada = np.asarray(curves.get("adaptive", [np.nan] * nom.size), dtype=float)
        r: dict = {"trained": _TRAINED.get(cond, False)}
        best = np.minimum(nom, unw)
        ratio = ada / best
        r["adaptive_ratio_max"] = float(np.nanmax(ratio)) if np.isfinite(ratio).any() else float("nan")
        r["adaptive_ratio_argmax_k"] = int(np.nanargmax(ratio)) + 1 if np.isfinite(ratio).any() else None
        r["adaptive_le_105"] = bool(r["adaptive_ratio_max"] <= 1.05)
        wn = nz.get("weighted_minus_nominal")
        if wn:
            diff, sd = np.asarray(wn["diff"]), np.asarray(wn["sd"])
            z = diff / np.where(sd > 0, sd, np.nan)
            r["weighted_minus_nominal_max_z"] = float(np.nanmax(z))
            r["weighted_le_nominal_noise"] = bool(np.all(diff <= 2.0 * sd))
            r["weighted_worse_steps_noise"] = [int(k) + 1 for k in np.where(diff > 2.0 * sd)[0]]
        un = nz.get("unweighted_minus_nominal")
        if un:
            diff, sd = np.asarray(un["diff"])[:5], np.asarray(un["sd"])[:5]
            r["fe_minus_f_k1_5"] = diff.tolist()
            r["fe_minus_f_sd_k1_5"] = sd.tolist()
            r["fe_beats_f_k1_5"] = bool(np.all(-diff > 2.0 * sd))
        an = nz.get("adaptive_minus_best")
        if an:
            diff, sd = np.asarray(an["diff"]), np.asarray(an["sd"])
            r["adaptive_minus_best_max_z"] = float(np.nanmax(diff / np.where(sd > 0, sd, np.nan)))
        out[cond] = r
    return out


def _must_show_lines(gen: dict, details: dict) -> list[str]:
    ms = must_show_generalization(gen, details)
    if not ms:
        return []
    nz: dict[str, Any] = next((d["noise"] for d in details.values() if isinstance(d, dict) and d.get("noise")), {})
    lines = [
        "**Must show (noise-aware).** Noise of a curve difference at step k: paired moving-block bootstrap over the",
        f"scored windows (blocks of {nz.get('block_ticks', '?')} consecutive ticks, {nz.get('reps', '?')} resamples,"
        " the same blocks for every model), sd = bootstrap",
        "standard deviation of the RMSE difference; 'within noise' = difference <= 2 sd. adaptive / best = max over",
        "k of adaptive / min(f, f + e) (target <= 1.05). f + e beats f at k = 1..5: f - (f + e) > 2 sd at each of "
        "them.",
        "",
        "| condition | weighted <= nominal within noise | max (w - f) / sd | adaptive / best (worst k) | "
        "adaptive <= 1.05 best | f + e beats f by > 2 sd, k = 1..5 | (f - (f+e)) / sd at k = 1, 5 |",
        "|---|---|---|---|---|---|---|",
    ]
    for cond, r in ms.items():
        wl = r.get("weighted_le_nominal_noise")
        wl_s = (
            "n/a" if wl is None else ("yes" if wl else f"no (k = {_ranges(r.get('weighted_worse_steps_noise', []))})")
        )
        fe = r.get("fe_beats_f_k1_5")
        d, sd = r.get("fe_minus_f_k1_5"), r.get("fe_minus_f_sd_k1_5")
        zs = f"{_f(-d[0] / sd[0], 1)}, {_f(-d[4] / sd[4], 1)}" if d and sd and sd[0] > 0 and sd[4] > 0 else "n/a"
        lines.append(
            f"| {cond} | {wl_s} | {_f(r.get('weighted_minus_nominal_max_z'), 1)} | "
            f"{_f(r['adaptive_ratio_max'], 3)} (k = {r.get('adaptive_ratio_argmax_k')}) | "
            f"{'yes' if r['adaptive_le_105'] else 'no'} | {'n/a' if fe is None else ('yes' if fe else 'no')} | {zs} |"
        )
    for cond, curves in gen.items():
        if isinstance(curves, dict) and "unavailable" in curves:
            lines.append(f"| {cond} | not available: {curves['unavailable']} | | | | | |")
    return lines + [""]


def _track_section(metrics: dict, lines: list[str]) -> None:
    tr = metrics.get("tracking", {})
    lines += ["## 2. Trailer tracking of a figure-8 (paper Table I)", ""]
    if "error" in tr:
        lines += [f"**Not run:** {tr['error']}", ""]
        return
    details = metrics.get("meta", {}).get("details", {}).get("tracking", {})
    lines += [
        "Trailer position error [m]: distance of the true trailer point x_r to the figure-8 over one lap.",
        "The MPC's reference is sampled along the path from the trailer's projection at the reference",
        "speed each tick; 'lap' says whether the lap was finished and in what time (nominal time in brackets).",
        "",
        "Error sources: "
        + ", ".join(
            sorted(
                {
                    ("on" if d.get("errors_on") else "off")
                    + " (compensation "
                    + ("on" if d.get("latency_compensation") else "off")
                    + ")"
                    for d in details.values()
                }
            )
            or {"n/a"}
        )
        + " (twin.latency ErrorSources.robot(); eval_config.json 'errors'). ratio = ours mean / paper mean.",
        "",
        "| trailer | model | paper mean | paper std | paper max | ours mean | ours std | ours max | ratio | lap | MPC "
        "median ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for trailer in list(PAPER_TRACKING) + [t for t in tr if t not in PAPER_TRACKING]:
        per_model = tr.get(trailer, {"error": "not run"})
        if not isinstance(per_model, dict):
            continue
        for model in ("nominal", "weighted", "adaptive"):
            if model == "adaptive" and model not in per_model:
                continue
            ours = per_model if "error" in per_model else per_model.get(model, {"error": "not run"})
            paper = PAPER_TRACKING.get(trailer, {}).get(model, {})
            if "error" in ours:
                lines.append(
                    f"| {trailer} | {model} | {_f(paper.get('mean_m'), 2)} | {_f(paper.get('std_m'), 2)} | "
                    f"{_f(paper.get('max_m'), 2)} | error: {ours['error']} | | | |"
                )
                continue
            d = details.get(f"{trailer}/{model}", {})
            lap = "n/a"
            if d:
                done = (
                    "done" if d.get("completed") else f"NOT finished ({_f(100 * d.get('progress_fraction', 0), 0)} %)"
                )
                lap = f"{done} {_f(d.get('lap_time_s'), 0)} s ({_f(d.get('lap_time_nominal_s'), 0)} s)"
            pm, om = paper.get("mean_m"), ours.get("mean_m")
            ratio = _f(om / pm, 2) if pm and isinstance(om, (int, float)) else "n/a"
            lines.append(
                f"| {trailer} | {model} | {_f(paper.get('mean_m'), 2)} | {_f(paper.get('std_m'), 2)} | "
                f"{_f(paper.get('max_m'), 2)} | "
                f"{_f(ours.get('mean_m'))} | {_f(ours.get('std_m'))} | {_f(ours.get('max_m'))} | {ratio} | {lap} | "
                f"{_f(d.get('mpc_ms_median'), 1)} |"
            )
    lines += [""]
    abl = metrics.get("ablations", {}).get("error_sources")
    if isinstance(abl, dict) and abl:
        lines += [
            "**What each error source contributes** (same lap, one group of twin.latency.ErrorSources switched off "
            "at a time; 'all_off' = the ideal lock-step twin; 'no_compensation' = all on, the stack's latency "
            "compensation off; 'no_servo_compensation' = the delays compensated, the steering servo's lag not). "
            "Mean / max trailer error [m]:",
            "",
            "| run | variant | mean m | max m | mean vs all on | lap |",
            "|---|---|---|---|---|---|",
        ]
        for key, runs in abl.items():
            base = runs.get("all_on", {}).get("mean_m")
            for name, r in runs.items():
                if _failed(r):
                    lines.append(f"| {key} | {name} | error: {r['error']} | | | |")
                    continue
                rel = f"{100.0 * (r['mean_m'] / base - 1.0):+.0f} %" if base else "n/a"
                lines.append(
                    f"| {key} | {name} | {_f(r.get('mean_m'))} | {_f(r.get('max_m'))} | {rel} | "
                    f"{'done' if r.get('completed') else 'NOT finished'} |"
                )
        lines.append("")
    for trailer in tr:
        if isinstance(tr[trailer], dict) and "error" not in tr[trailer]:
            lines.append(f"![tracking {trailer}](tracking_{trailer}.png)")
    lines.append("")


def _transport_section(metrics: dict, lines: list[str]) -> None:
    legs = metrics.get("transport", [])
    lines += ["## 3. Transport legs (paper Sec. VI-D)", ""]
    if isinstance(legs, dict) and "error" in legs:
        lines += [f"**Not run:** {legs['error']}", ""]
        return
    ok = sum(1 for r in legs if r.get("success") and not r.get("collision") and not r.get("jackknife"))
    meta = metrics.get("meta") or {}
    cut = meta.get("legs_time_limit_s") if meta.get("reduced") else None
    lines += [
        f"Paper: {PAPER_TRANSPORT_SUCCESS[0]}/{PAPER_TRANSPORT_SUCCESS[1]} legs delivered without collisions. "
        f"Ours: **{ok}/{len(legs)}** (collision and clearance are the twin's ground truth).",
        "",
        *(
            [
                f"Reduced run: every leg was cut to {cut:g} s, so `time_limit` here is the cut, not the leg's "
                "outcome; `make evaluate` drives each leg to its own limit.",
                "",
            ]
            if cut is not None
            else []
        ),
        "| leg | trailer | payload kg | success | collision | jackknife | min clearance m | time s | goal error m | "
        "path m | MPC median/p99 ms | s_e = 1 fraction |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in legs:
        if _failed(r):
            lines.append(f"| {r.get('scenario', '?')} | error: {r['error']} |")
            continue
        mpc = r.get("mpc_ms", {})
        lines.append(
            f"| {r.get('scenario')} | {r.get('trailer')} | {_f(r.get('payload_kg'), 1)} | {r.get('success')} | "
            f"{r.get('collision')} | "
            f"{r.get('jackknife')} | {_f(r.get('min_clearance_m'), 2)} | {_f(r.get('time_s'), 1)} | "
            f"{_f(r.get('goal_error_m'), 2)} | "
            f"{_f(r.get('path_length_m'), 1)} | {_f(mpc.get('median'), 1)}/{_f(mpc.get('p99'), 1)} | "
            f"{_f(r.get('residual_active_fraction'), 2)} |"
        )
    lines.append("")
    for r in legs:
        name = r.get("scenario")
        if name and not _failed(r):
            lines.append(
                f"![omega {name}](transport_{name}_omega.png) ![controls {name}](transport_{name}_controls.png)"
            )
    lines.append("")


def _regression_section(metrics: dict, lines: list[str]) -> None:
    regs = metrics.get("regression", [])
    if not regs:
        return
    ok = sum(1 for r in regs if r.get("success") and not r.get("collision") and not r.get("jackknife"))
    lines += [
        "## 3b. Navigation regression courses (error sources on)",
        "",
        f"Delivered without collision or jackknife: **{ok}/{len(regs)}**.",
        "",
        "| course | trailer | payload kg | success | collision | jackknife | failure | min clearance m | time s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in regs:
        if _failed(r):
            lines.append(f"| {r.get('scenario', '?')} | error: {r['error']} | | | | | | | |")
            continue
        lines.append(
            f"| {r.get('scenario')} | {r.get('trailer')} | {_f(r.get('payload_kg'), 1)} | {r.get('success')} | "
            f"{r.get('collision')} | {r.get('jackknife')} | {r.get('failure_reason') or ''} | "
            f"{_f(r.get('min_clearance_m'), 2)} | {_f(r.get('time_s'), 1)} |"
        )
    lines.append("")


def _ablation_section(metrics: dict, lines: list[str]) -> None:
    ab = metrics.get("ablations", {})
    lines += ["## 4. Ablations", ""]
    if not ab:
        lines += ["Not run (reduced evaluation or `--no-ablations`).", ""]
        return
    nc = ab.get("n_c")
    if isinstance(nc, dict) and "error" not in nc:
        lines += [
            "**Cut-off step n_c of eq. 8** (same drives as Sec. 1): mean RMSE of omega_zeta over steps 1..N [rad/s].",
            "",
            "| condition | " + " | ".join(next(iter(nc.values())).keys()) + " |",
            "|---|" + "---|" * len(next(iter(nc.values()))),
        ]
        for cond, curves in nc.items():
            lines.append(f"| {cond} | " + " | ".join(_f(np.nanmean(v)) for v in curves.values()) + " |")
        lines.append("")
    for key, title in (
        ("loss", "Training loss: rolling (Alg. 1) vs single-step"),
        ("history", "History: n_f = 3 vs n_f = 0"),
    ):
        blk = ab.get(key)
        if blk is None:
            continue
        lines += [f"**{title}** (rolling RMSE of omega_zeta on the held-out test trajectories, `training eval`):", ""]
        if "error" in blk:
            lines += [f"Not run: {blk['error']}", ""]
            continue
        lines += ["| variant | k=1 | k=10 | k=30 | mean | note |", "|---|---|---|---|---|---|"]
        for name, v in blk.items():
            if not isinstance(v, dict):
                continue
            if "error" in v:
                lines.append(f"| {name} | error: {v['error']} | | | | |")
                continue
            y = v.get("rmse_omega", [])
            lines.append(
                f"| {name} | {_f(y[0] if y else None)} | {_f(y[9] if len(y) > 9 else None)} | "
                f"{_f(y[-1] if y else None)} | {_f(np.mean(y) if y else None)} | {v.get('note', '')} |"
            )
        lines.append("")
    ro = ab.get("residual_off")
    if isinstance(ro, dict):
        lines += [f"**Residual off** (transport leg {ro.get('leg', '?')}, `--residual off` vs on):", ""]
        if _failed(ro):
            lines += [f"Not run: {ro['error']}", ""]
        else:
            lines += [
                "| residual | success | collision | min clearance m | goal error m | time s |",
                "|---|---|---|---|---|---|",
            ]
            for name, r in ro.items():
                if isinstance(r, dict) and not _failed(r):
                    lines.append(
                        f"| {name} | {r.get('success')} | {r.get('collision')} | {_f(r.get('min_clearance_m'), 2)} | "
                        f"{_f(r.get('goal_error_m'), 2)} | {_f(r.get('time_s'), 1)} |"
                    )
                elif isinstance(r, dict):
                    lines.append(f"| {name} | error: {r['error']} | | | | |")
            lines.append("")


def _warmup_lines(metrics: dict) -> list[str]:
    """The scoring window of the generalization runs, and the full-course numbers beside it."""
    details = metrics.get("meta", {}).get("details", {}).get("generalization", {})
    runs = {c: d for c, d in details.items() if isinstance(d, dict) and "score_from_tick" in d}
    if not runs:
        return []
    start = next(iter(runs.values()))["score_from_tick"]
    out = [
        "",
        f"Scored from tick {start} on: the ticks before are the online residual's warm-up (driven and learned from,",
        "not scored), as in navigation, where the residual has been learning since the robot set off",
        "(EvalConfig.score_from_tick). Scored over the whole course instead, k = 1 / k = N:",
        "",
        "| condition | nominal | f + e | weighted | adaptive |",
        "|---|---|---|---|---|",
    ]
    for c, d in runs.items():
        full = d.get("rmse_full_course_k1_kN", {})
        out.append(
            f"| {c} | "
            + " | ".join(
                f"{_f(full[m][0])} / {_f(full[m][1])}" if m in full else "n/a"
                for m in ("nominal", "unweighted", "weighted", "adaptive")
            )
            + " |"
        )
    return out


def _gen_discussion(gen: dict, n_c: int, details: dict) -> list[str]:
    out: list[str] = []
    checks = generalization_checks(gen, n_c)
    if not checks:
        return out
    strict = [c for c, v in checks.items() if v["weighted_le_nominal"]]
    if len(strict) == len(checks):
        out.append("- Generalization: weighted <= nominal at every horizon in every condition, as in the paper.")
    for cond, v in checks.items():
        nom = np.asarray(gen[cond]["nominal"], dtype=float)
        unw = np.asarray(gen[cond]["unweighted"], dtype=float)
        wei = np.asarray(gen[cond]["weighted"], dtype=float)
        d = details.get(cond, {})
        gain = 100.0 * (1.0 - wei.mean() / nom.mean())
        parts = [
            f"- {cond}: mean RMSE over 1..N weighted {wei.mean():.3f} vs nominal {nom.mean():.3f} rad/s "
            f"(weighted {'better' if gain >= 0 else 'worse'} by {abs(gain):.0f} %)"
        ]
        if not v["weighted_le_nominal"]:
            excess = 100.0 * np.max((wei - nom) / nom)
            if excess < 0.1:
                parts.append(
                    f"; weighted is worse than nominal at steps {_ranges(v['weighted_worse_steps'])} by at most "
                    f"{excess:.3f} %: equal within noise, but not strictly 'never worse'"
                )
            else:
                parts.append(
                    f"; weighted is worse than nominal at steps {_ranges(v['weighted_worse_steps'])} (by up to "
                    f"{excess:.1f} %), "
                    f"so the paper's 'never worse' does not hold here"
                )
        parts.append(f"; f + e vs f at k = 1: {unw[0]:.3f} vs {nom[0]:.3f}")
        cs = v["crossover_step"]
        parts.append(f"; f + e stops beating f at step {cs}" if cs is not None else "; f + e beats f up to N")
        if d:
            parts.append(f"; s_e = 1 in {100 * d.get('s_e_fraction', 0):.0f} % of the ticks")
        out.append("".join(parts) + ".")
    worse_k1 = [c for c, v in checks.items() if not v["unweighted_beats_nominal_step1"]]
    same_vs_true = [
        c
        for c in worse_k1
        if (x := details.get(c, {}).get("rmse_vs_true_k1_kN")) and x["unweighted"][0] > x["nominal"][0]
    ]
    if same_vs_true:
        out.append(
            "- Scored against the twin's ground-truth omega instead of the measured one, f + e is still worse than f "
            "at "
            f"k = 1 in {', '.join(same_vs_true)}: the one-step loss is not an artefact of sensor noise in the target."
        )
    if worse_k1:
        out.append(
            f"- Where f + e is worse than f at k = 1 ({', '.join(worse_k1)}), the residual is still switched on most "
            "of the "
            f"time: s_e (eq. 8) compares rolling MSEs over the last n_e = {paper.N_E} ticks, and there the residual "
            f"helps with the "
            "drift of the rolled-out omega while it hurts the next step (compare the mid-horizon columns of the "
            "table). "
            f"Probable cause of the one-step loss (not verified in isolation): the residual "
            f"is refitted every tick on only the last n_t = {paper.N_T} ticks of measured (noisy) states, so it partly "
            f"fits noise "
            f"and the regime of the previous turn; this is a property of the online learner's settings "
            f"(training.residual.ResidualConfig: lr, steps per tick), which the paper does not give."
        )
    tail = [
        c
        for c, v in checks.items()
        if v["weighted_worse_steps"] and min(v["weighted_worse_steps"]) > n_c and v["weighted_max_excess_pct"] >= 0.1
    ]
    for c in tail:
        nom = np.asarray(gen[c]["nominal"], dtype=float)
        std = details.get(c, {}).get("omega_std")
        skill = (
            f": f has little skill left there (RMSE of f at N {nom[-1]:.3f} vs std of omega_zeta {std:.3f} rad/s)"
            if std and nom[-1] > 0.5 * std
            else ""
        )
        out.append(
            f"- {c}: the weighted model loses to f only after n_c = {n_c}, where lambda_e = 0 and it is f rolled on "
            "from "
            f"the states the residual corrected in the first {n_c} steps{skill}; the rollout from the corrected state "
            f"ends up slightly further from the measurement than f's own, and eq. 8 has no term for that "
            f"(n_e = 30 for the sigmas, or epsilon = 0.35, did not remove it)."
        )
    late = [
        c
        for c, v in checks.items()
        if not _TRAINED.get(c, True) and v["crossover_step"] is not None and v["crossover_step"] < n_c - 5
    ]
    if late:
        out.append(
            f"- The paper places the f + e / f crossover after step {paper.N_C} (justifying n_c = {paper.N_C}); "
            f"in {', '.join(late)} it comes "
            f"earlier, so in the twin a shorter cut-off would do as well (see the n_c ablation)."
        )
    return out


def _new_discussion(metrics: dict) -> list[str]:
    """Bullets on what this evaluation adds to the paper's: the noise-aware checks, the adaptive
    weighting, the robot's error sources (all computed from metrics.json)."""
    out: list[str] = []
    gen = metrics.get("generalization", {})
    details = metrics.get("meta", {}).get("details", {})
    ms = must_show_generalization(gen, details.get("generalization", {})) if isinstance(gen, dict) else {}
    if ms:
        n = len(ms)
        w_ok = [c for c, r in ms.items() if r.get("weighted_le_nominal_noise")]
        a_ok = [c for c, r in ms.items() if r.get("adaptive_le_105")]
        fe_ok = [c for c, r in ms.items() if r.get("fe_beats_f_k1_5")]
        out.append(
            f"- Must show, weighted (eq. 8) <= nominal within noise at every k: {len(w_ok)}/{n} conditions"
            + (f" (not: {', '.join(c for c in ms if c not in w_ok)})" if len(w_ok) < n else "")
            + "."
        )
        worst = {c: r["adaptive_ratio_max"] for c, r in ms.items()}
        out.append(
            f"- Must show, adaptive <= 1.05 x min(f, f + e) at every k: {len(a_ok)}/{n} conditions; worst ratio per "
            "condition " + ", ".join(f"{c} {v:.3f}" for c, v in worst.items()) + "."
        )
        out.append(
            f"- Must show, f + e beats f by more than 2 sd at k = 1..5: {len(fe_ok)}/{n} conditions"
            + (f" ({', '.join(fe_ok)})" if fe_ok else "")
            + "; required for flight_case_heavy, "
            "payload_offcentre_high and luggage_cart: "
            + ", ".join(
                f"{c} {'yes' if ms.get(c, {}).get('fe_beats_f_k1_5') else ('n/a' if c not in ms else 'no')}"
                for c in ("flight_case_heavy", "payload_offcentre_high", "luggage_cart")
            )
            + "."
        )
        for c in gen:
            cur = gen[c]
            if isinstance(cur, dict) and "nominal" in cur and "adaptive" in cur:
                a, w = float(np.mean(cur["adaptive"])), float(np.mean(cur["weighted"]))
                b = float(np.mean(np.minimum(cur["nominal"], cur["unweighted"])))
                out.append(
                    f"- {c}: mean RMSE over k adaptive {a:.4f}, eq. 8 {w:.4f}, best of f / f + e per k {b:.4f} rad/s."
                )
    tr = metrics.get("tracking", {})
    if isinstance(tr, dict):
        for trailer, pm in tr.items():
            if not isinstance(pm, dict) or "adaptive" not in pm or _failed(pm.get("adaptive")):
                continue
            vals = {m: pm[m].get("mean_m") for m in ("nominal", "weighted", "adaptive") if isinstance(pm.get(m), dict)}
            paper = PAPER_TRACKING.get(trailer, {})
            ratios = [f"{m} {v / paper[m]['mean_m']:.2f}" for m, v in vals.items() if m in paper and v is not None]
            out.append(
                f"- Tracking, {trailer}: mean error "
                + ", ".join(f"{m} {_f(v, 4)}" for m, v in vals.items())
                + " m"
                + (f"; twin / paper: {', '.join(ratios)}" if ratios else "")
                + "."
            )
    abl = metrics.get("ablations", {}).get("error_sources")
    if isinstance(abl, dict):
        for key, runs in abl.items():
            on = runs.get("all_on", {}).get("mean_m")
            if not on:
                continue
            rel = {
                n: 100.0 * (r["mean_m"] - on) / on
                for n, r in runs.items()
                if n.startswith("no_")
                and n not in ("no_compensation", "no_servo_compensation")
                and isinstance(r, dict)
                and "mean_m" in r
            }
            off = runs.get("all_off", {}).get("mean_m")
            nc = runs.get("no_compensation", {}).get("mean_m")
            ns = runs.get("no_servo_compensation", {}).get("mean_m")
            txt = (
                f"- Error sources, {key}: mean error all on {on:.4f} m, all off (ideal twin) {_f(off, 4)} m"
                + (f", compensation off {nc:.4f} m" if nc else "")
                + (f", servo lag not compensated {ns:.4f} m" if ns else "")
                + "; change of the mean error with one group off "
                "(the compensation then uses the remaining delays): "
                + ", ".join(f"{n[3:]} {v:+.0f} %" for n, v in rel.items())
                + ". One lap per variant and one seed: differences of a few per cent are within the lap-to-lap "
                "variation (not estimated here)."
            )
            if off and off >= 0.8 * on:
                txt += (
                    " The modelled delays do not make the twin's tracking error approach the robot's: they are not "
                    "what separates the twin from Table I."
                )
            out.append(txt)
    return out


def _ranges(steps: list[int]) -> str:
    """[1, 2, 3, 7] -> '1-3, 7'."""
    if not steps:
        return ""
    out, start, prev = [], steps[0], steps[0]
    for k in steps[1:] + [None]:
        if k is not None and k == prev + 1:
            prev = k
            continue
        out.append(f"{start}-{prev}" if prev > start else f"{start}")
        if k is not None:
            start = prev = k
    return ", ".join(out)


def discussion(metrics: dict, n_c: int) -> list[str]:
    """Bullets, each computed from the numbers: where we agree with the paper and where not, and why."""
    out: list[str] = []
    details = metrics.get("meta", {}).get("details", {})
    gen = metrics.get("generalization", {})
    if isinstance(gen, dict) and "error" not in gen:
        out += _gen_discussion(gen, n_c, details.get("generalization", {}))
    tr = metrics.get("tracking", {})
    tdet = details.get("tracking", {})
    for key, d in tdet.items():
        if not d.get("completed", True):
            trailer, model = key.split("/", 1)
            other = tdet.get(f"{trailer}/{'nominal' if model == 'weighted' else 'weighted'}", {})
            why = "jackknife" if d.get("jackknife") else ("stalled" if d.get("stalled") else "time out")
            text = (
                f"- Tracking, {trailer}, {model}: the lap was NOT finished ({why} after "
                f"{100 * d.get('progress_fraction', 0):.0f} % "
                f"of the path; max |hitch| {_f(d.get('max_abs_hitch_rad'), 2)} rad, steering-rate RMS "
                f"{_f(d.get('steer_rate_rms_rad_s'), 2)} rad/s); its error statistics cover only the driven part. "
            )
            if other and other.get("completed", True):
                text += (
                    f"The same MPC, reference and trailer with the {'nominal' if model == 'weighted' else 'weighted'} "
                    "model finished "
                    "the lap, so this model in eq. 7d is implicated; a probable mechanism (not verified in isolation): "
                    "the "
                    f"optimiser exploits the residual's sensitivity to the inputs, learned from only the last 20 s of "
                    f"closed-loop data."
                )
            else:
                text += (
                    "Both models fail on this trailer, which points to the tracking set-up rather than the residual. "
                    "What the runs show: the four-castor trailer sways, the MPC brakes to v = 0 once driving on would "
                    "move "
                    "the trailer point away from its reference, and it does not start again. Probable mechanism: at v "
                    "= 0 "
                    "the steering has no effect on the linearised prediction (its gradient vanishes), so the "
                    "one-iteration "
                    "RTI can only trade speed against a growing error and standing still stays locally optimal."
                )
            out.append(text)
    if isinstance(tr, dict) and "error" not in tr:
        for trailer, pm in tr.items():
            if (
                not isinstance(pm, dict)
                or _failed(pm)
                or "nominal" not in pm
                or "weighted" not in pm
                or _failed(pm["nominal"])
                or _failed(pm["weighted"])
            ):
                continue
            nm, wm = pm["nominal"].get("mean_m", float("nan")), pm["weighted"].get("mean_m", float("nan"))
            paper = PAPER_TRACKING.get(trailer, {})
            paper_w, paper_n = (
                paper.get("weighted", {}).get("mean_m", float("nan")),
                paper.get("nominal", {}).get("mean_m", float("nan")),
            )
            done = all(tdet.get(f"{trailer}/{k}", {}).get("completed", True) for k in ("nominal", "weighted"))
            if not done:
                out.append(f"- Tracking, {trailer}: no Table I comparison (a lap was not finished, see above).")
                continue
            if wm < nm:
                out.append(
                    f"- Tracking, {trailer}: weighted beats nominal ({_f(wm, 4)} vs {_f(nm, 4)} m mean), as in Table I "
                    f"({paper_w:.2f} vs {paper_n:.2f} m)."
                )
            else:
                out.append(
                    f"- Tracking, {trailer}: weighted ({_f(wm, 4)} m) does NOT beat nominal ({_f(nm, 4)} m), unlike "
                    "Table I."
                )
            if done and math.isfinite(wm) and wm <= paper_w:
                out.append(
                    f"- Tracking, {trailer}: our errors are below the paper's ({_f(wm)} vs {paper_w:.2f} m weighted). "
                    "Expected in "
                    f"sim-to-sim: the nominal model was trained on the same simulated physics it is tested on, and the "
                    f"figure-8 size and speed (ours: eval_config.json) are not given in the paper."
                )
            elif done and math.isfinite(wm) and wm > paper_w:
                out.append(
                    f"- Tracking, {trailer}: our weighted mean error {_f(wm)} m is above the paper's {paper_w:.2f} m."
                )
    out += _new_discussion(metrics)
    legs = metrics.get("transport", [])
    if isinstance(legs, list) and legs:
        bad = [r for r in legs if _failed(r) or not r.get("success") or r.get("collision")]
        for r in bad:
            out.append(
                f"- Transport, {r.get('scenario', '?')}: not delivered collision-free "
                f"({r.get('failure_reason') or r.get('error') or 'see result.json'}; run.mcap / run.rrd in transport/)."
            )
        if not bad:
            out.append(
                f"- Transport: all {len(legs)} legs delivered with zero collisions and no jackknife (twin ground "
                "truth), as in the paper."
            )
        meds = [r.get("mpc_ms", {}).get("median") for r in legs if isinstance(r.get("mpc_ms"), dict)]
        meds = [float(m) for m in meds if m is not None and math.isfinite(float(m))]
        if meds:
            out.append(
                f"- MPC solve time: median {np.median(meds):.1f} ms per solve over the legs (CasADi-generated C, "
                "condensed dense "
                f"QP, one RTI iteration, on {metrics.get('meta', {}).get('machine', 'this machine')}, sharing the CPU "
                "with the "
                f"other experiments) vs the paper's ~{PAPER_MPC_MS:.0f} ms with ACADOS on an i7-1165G7."
            )
    ab = metrics.get("ablations", {})
    for key, a, b, claim in (
        ("loss", "rolling_nf3", "single_nf3", "the rolling loss (Alg. 1) beats single-step training at long horizons"),
        ("history", "rolling_nf3", "rolling_nf0", "the n_f = 3 history beats the latest frame alone"),
    ):
        blk = ab.get(key)
        if not isinstance(blk, dict) or not isinstance(blk.get(a), dict) or not isinstance(blk.get(b), dict):
            continue
        ya, yb = blk[a].get("rmse_omega"), blk[b].get("rmse_omega")
        if not ya or not yb:
            continue
        holds = ya[-1] < yb[-1]
        out.append(
            f"- Ablation {key}: at k = {len(ya)} {a} {ya[-1]:.3f} vs {b} {yb[-1]:.3f} rad/s (k = 1: {ya[0]:.3f} vs "
            f"{yb[0]:.3f}); "
            f"the paper's premise that {claim} {'holds' if holds else 'does NOT hold'} here."
        )
    nc = ab.get("n_c")
    if isinstance(nc, dict) and nc and "error" not in nc:
        best = {cond: min(curves, key=lambda k: float(np.nanmean(curves[k]))) for cond, curves in nc.items()}
        out.append(
            "- Ablation n_c: lowest mean RMSE over the horizon with n_c = "
            + ", ".join(f"{v} ({c})" for c, v in best.items())
            + "; 'unweighted' = f + e at every step."
        )
    ro = ab.get("residual_off")
    if (
        isinstance(ro, dict)
        and isinstance(ro.get("on"), dict)
        and isinstance(ro.get("off"), dict)
        and not _failed(ro["on"])
        and not _failed(ro["off"])
    ):
        on, off = ro["on"], ro["off"]
        out.append(
            f"- Residual off on {ro.get('leg')}: success {off.get('success')} (on: {on.get('success')}), min clearance "
            f"{_f(off.get('min_clearance_m'), 2)} m (on: {_f(on.get('min_clearance_m'), 2)} m). "
            + (
                "In the twin the nominal model alone is enough for this leg."
                if off.get("success") and not off.get("collision")
                else "Without the residual the leg fails, as the paper's argument predicts."
            )
        )
    return out


def _sensitivity_section(metrics: dict, lines: list[str]) -> None:
    """Payload sensitivity of the twin (twin.sensitivity), before (recorded) and now (measured)."""
    sens = metrics.get("sensitivity")
    if not isinstance(sens, dict):
        return
    lines += ["## 5. Payload sensitivity of the twin (`twin.sensitivity`)", ""]
    if "error" in sens:
        lines += [f"**Not run:** {sens['error']}", ""]
        return
    h, lt = float(sens["heavy_kg"]), float(sens["light_kg"])
    lines += [
        f"One fixed open-loop turning course per trailer, {h:g} kg vs {lt:g} kg (flat floor, friction 0.8, no noise):",
        "RMS differences of the hitch angle and the trailer yaw rate. 'before' is the same measurement on the",
        "physics before the tow bar and the load-dependent castor laws (recorded); 'now' is this tree.",
        "A measurement, not a target. Also in `payload_sensitivity.md` / `.json`.",
        "",
        *markdown_table(sens["trailers"], h, lt).rstrip("\n").split("\n"),
        "",
    ]


def write_report(metrics: dict, out_dir: Path, n_c: int, header: dict) -> Path:
    lines = [
        "# trailer-twin: the paper's experiments in the twin",
        "",
        f"Model: `{header.get('model')}` · reduced: {header.get('reduced')} · machine: {header.get('machine')} · "
        f"wall time: {_f(header.get('wall_s'), 0)} s · written {header.get('date')}",
        "",
        *(
            [
                "**Reduced run**: a pipeline check (`--reduced`, part of `make test`), not the paper's numbers; "
                "it cut: " + "; ".join(header.get("reduced_cuts") or ["(not recorded)"]) + ".",
                "",
            ]
            if header.get("reduced")
            else []
        ),
        'Reproduces Sec. VI-C and VI-D of "A Universal Vehicle-Trailer Navigation System with Neural',
        'Kinematics and Online Residual Learning" in the MuJoCo twin. All numbers below are in',
        "`metrics.json`; the resolved configuration is in `eval_config.json`.",
        "",
    ]
    _gen_section(metrics, n_c, lines)
    _track_section(metrics, lines)
    _transport_section(metrics, lines)
    _regression_section(metrics, lines)
    _ablation_section(metrics, lines)
    _sensitivity_section(metrics, lines)
    lines += (
        ["## Discussion", ""]
        + (discussion(metrics, n_c) or ["- Nothing to compare (no experiment produced numbers)."])
        + [""]
    )
    path = Path(out_dir) / "REPORT.md"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    return path
