"""The discussion of ``REPORT.md``: bullets, each computed from ``metrics.json`` (where we agree
with the paper and where not, and why); the words are the ``D_*`` templates of
:mod:`experiments.report_text`."""

from __future__ import annotations

import math

import numpy as np

from twin import paper

from . import report_text as R
from .checks import GeneralizationCheck, all_curves, generalization_checks, must_show_generalization
from .config import PAPER_MPC_MS, PAPER_TRACKING
from .registry import CONDITIONS
from .report_text import fmt, one


def _trained(cond: str, unknown: bool) -> bool:
    return CONDITIONS[cond].trained if cond in CONDITIONS else unknown


def discussion(metrics: dict, n_c: int) -> list[str]:
    """Bullets, each computed from the numbers: where we agree with the paper and where not, and why."""
    details = metrics.get("meta", {}).get("details", {})
    gen = metrics.get("generalization", {})
    out: list[str] = []
    if isinstance(gen, dict) and "error" not in gen:
        out += _gen_discussion(gen, n_c, details.get("generalization", {}))
    out += _incomplete_laps(details.get("tracking", {}))
    out += _table_one(metrics.get("tracking", {}), details.get("tracking", {}))
    out += _new_discussion(metrics)
    out += _transport(metrics.get("transport", []), metrics.get("meta", {}).get("machine", "this machine"))
    out += _ablations(metrics.get("ablations", {}))
    return out


# ---- generalization ------------------------------------------------------------------------------
def _gen_discussion(gen: dict, n_c: int, details: dict) -> list[str]:
    checks = generalization_checks(gen, n_c)
    if not checks:
        return []
    out: list[str] = []
    if all(v.weighted_le_nominal for v in checks.values()):
        out.append(R.D_GEN_ALL_LE)
    curves = all_curves(gen)
    for cond, v in checks.items():
        out.append(_condition_bullet(cond, v, curves[cond], details.get(cond, {})))
    worse_k1 = [c for c, v in checks.items() if not v.unweighted_beats_nominal_step1]
    same_vs_true = [
        c
        for c in worse_k1
        if (x := details.get(c, {}).get("rmse_vs_true_k1_kN")) and x["unweighted"][0] > x["nominal"][0]
    ]
    if same_vs_true:
        out.append(one(R.D_GEN_VS_TRUE, conds=", ".join(same_vs_true)))
    if worse_k1:
        out.append(one(R.D_GEN_WORSE_K1, conds=", ".join(worse_k1), n_e=paper.N_E, n_t=paper.N_T))
    for c, v in checks.items():
        if v.weighted_worse_steps and min(v.weighted_worse_steps) > n_c and v.weighted_max_excess_pct >= 0.1:
            out.append(_tail_bullet(c, n_c, np.asarray(curves[c].nominal, dtype=float), details.get(c, {})))
    late = [
        c
        for c, v in checks.items()
        if not _trained(c, True) and v.crossover_step is not None and v.crossover_step < n_c - 5
    ]
    if late:
        out.append(one(R.D_GEN_EARLY_CROSSOVER, paper_n_c=paper.PAPER_HORIZON.n_c, conds=", ".join(late)))
    return out


def _condition_bullet(cond: str, v: GeneralizationCheck, cv, d: dict) -> str:
    nom, unw, wei = (np.asarray(y, dtype=float) for y in (cv.nominal, cv.unweighted, cv.weighted))
    gain = 100.0 * (1.0 - wei.mean() / nom.mean())
    better = "better" if gain >= 0 else "worse"
    parts = [
        one(
            R.D_GEN_COND,
            cond=cond,
            wei=f"{wei.mean():.3f}",
            nom=f"{nom.mean():.3f}",
            better=better,
            gain=f"{abs(gain):.0f}",
        )
    ]
    if not v.weighted_le_nominal:
        excess = 100.0 * np.max((wei - nom) / nom)
        steps = R.ranges(v.weighted_worse_steps)
        if excess < 0.1:
            parts.append(one(R.D_GEN_WORSE_TINY, steps=steps, excess=f"{excess:.3f}"))
        else:
            parts.append(one(R.D_GEN_WORSE, steps=steps, excess=f"{excess:.1f}"))
    parts.append(one(R.D_GEN_K1, unw=f"{unw[0]:.3f}", nom=f"{nom[0]:.3f}"))
    cs = v.crossover_step
    parts.append(one(R.D_GEN_CROSSOVER, step=cs) if cs is not None else R.D_GEN_NO_CROSSOVER)
    if d:
        parts.append(one(R.D_GEN_S_E, pct=f"{100 * d.get('s_e_fraction', 0):.0f}"))
    return "".join(parts) + "."


def _tail_bullet(cond: str, n_c: int, nom: np.ndarray, d: dict) -> str:
    std = d.get("omega_std")
    skill = one(R.D_GEN_SKILL, rmse=f"{nom[-1]:.3f}", std=f"{std:.3f}") if std and nom[-1] > 0.5 * std else ""
    return one(R.D_GEN_TAIL, cond=cond, n_c=n_c, skill=skill)


# ---- what this evaluation adds: must show, adaptive weighting, error sources ---------------------
def _new_discussion(metrics: dict) -> list[str]:
    """Bullets on what this evaluation adds to the paper's: the noise-aware checks, the adaptive
    weighting, the robot's error sources (all computed from metrics.json)."""
    gen = metrics.get("generalization", {})
    details = metrics.get("meta", {}).get("details", {})
    out = _must_show(gen, details.get("generalization", {})) if isinstance(gen, dict) else []
    tr = metrics.get("tracking", {})
    if isinstance(tr, dict):
        out += _adaptive_tracking(tr)
    abl = metrics.get("ablations", {}).get("error_sources")
    if isinstance(abl, dict):
        out += [b for key, runs in abl.items() if (b := _error_source_bullet(key, runs))]
    return out


def _must_show(gen: dict, details: dict) -> list[str]:
    ms = must_show_generalization(gen, details)
    if not ms:
        return []
    n = len(ms)
    w_ok = [c for c, r in ms.items() if r.weighted_le_nominal_noise]
    a_ok = [c for c, r in ms.items() if r.adaptive_le_105]
    fe_ok = [c for c, r in ms.items() if r.fe_beats_f_k1_5]
    not_ok = one(R.D_MS_NOT, conds=", ".join(c for c in ms if c not in w_ok)) if len(w_ok) < n else ""
    worst = ", ".join(f"{c} {r.adaptive_ratio_max:.3f}" for c, r in ms.items())
    required = ", ".join(f"{c} {'n/a' if c not in ms else R.yes_no(ms[c].fe_beats_f_k1_5)}" for c in R.D_MS_REQUIRED)
    out = [
        one(R.D_MS_WEIGHTED, ok=len(w_ok), n=n, not_ok=not_ok),
        one(R.D_MS_ADAPTIVE, ok=len(a_ok), n=n, worst=worst),
        one(R.D_MS_FE, ok=len(fe_ok), n=n, which=f" ({', '.join(fe_ok)})" if fe_ok else "", required=required),
    ]
    for c, cv in all_curves(gen).items():
        if cv.adaptive is None:
            continue
        a, w = float(np.mean(cv.adaptive)), float(np.mean(cv.weighted))
        b = float(np.mean(np.minimum(cv.nominal, cv.unweighted)))
        out.append(one(R.D_ADAPTIVE_MEANS, cond=c, adaptive=f"{a:.4f}", weighted=f"{w:.4f}", best=f"{b:.4f}"))
    return out


def _adaptive_tracking(tr: dict) -> list[str]:
    out = []
    for trailer, pm in tr.items():
        if not isinstance(pm, dict) or "adaptive" not in pm or R.failed(pm.get("adaptive")):
            continue
        vals = {m: pm[m].get("mean_m") for m in ("nominal", "weighted", "adaptive") if isinstance(pm.get(m), dict)}
        ref = PAPER_TRACKING.get(trailer, {})
        ratios = [f"{m} {v / ref[m]['mean_m']:.2f}" for m, v in vals.items() if m in ref and v is not None]
        out.append(
            one(
                R.D_TRACK_ADAPTIVE,
                trailer=trailer,
                vals=", ".join(f"{m} {fmt(v, 4)}" for m, v in vals.items()),
                ratios=one(R.D_TRACK_RATIOS, ratios=", ".join(ratios)) if ratios else "",
            )
        )
    return out


def _error_source_bullet(key: str, runs: dict) -> str:
    on = runs.get("all_on", {}).get("mean_m")
    if not on:
        return ""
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
    txt = one(
        R.D_ERRSRC,
        key=key,
        on=f"{on:.4f}",
        off=fmt(off, 4),
        nc=one(R.D_ERRSRC_NC, v=f"{nc:.4f}") if nc else "",
        ns=one(R.D_ERRSRC_NS, v=f"{ns:.4f}") if ns else "",
        rel=", ".join(f"{n[3:]} {v:+.0f} %" for n, v in rel.items()),
    )
    return txt + R.D_ERRSRC_FAR if off and off >= 0.8 * on else txt


# ---- tracking ------------------------------------------------------------------------------------
def _other_model(model: str) -> str:
    return "nominal" if model == "weighted" else "weighted"


def _incomplete_laps(tdet: dict) -> list[str]:
    out = []
    for key, d in tdet.items():
        if d.get("completed", True):
            continue
        trailer, model = key.split("/", 1)
        other = tdet.get(f"{trailer}/{_other_model(model)}", {})
        why = "jackknife" if d.get("jackknife") else ("stalled" if d.get("stalled") else "time out")
        text = one(
            R.D_TRACK_INCOMPLETE,
            trailer=trailer,
            model=model,
            why=why,
            pct=f"{100 * d.get('progress_fraction', 0):.0f}",
            hitch=fmt(d.get("max_abs_hitch_rad"), 2),
            rate=fmt(d.get("steer_rate_rms_rad_s"), 2),
        )
        if other and other.get("completed", True):
            text += one(R.D_TRACK_OTHER_FINISHED, other=_other_model(model))
        else:
            text += R.D_TRACK_BOTH_FAIL
        out.append(text)
    return out


def _table_one(tr: object, tdet: dict) -> list[str]:
    """Our figure-8 errors against Table I, per trailer with both models' laps finished."""
    if not isinstance(tr, dict) or "error" in tr:
        return []
    out = []
    for trailer, pm in tr.items():
        if not isinstance(pm, dict) or R.failed(pm) or "nominal" not in pm or "weighted" not in pm:
            continue
        if R.failed(pm["nominal"]) or R.failed(pm["weighted"]):
            continue
        if not all(tdet.get(f"{trailer}/{k}", {}).get("completed", True) for k in ("nominal", "weighted")):
            out.append(one(R.D_TRACK_NO_TABLE, trailer=trailer))
            continue
        nm, wm = pm["nominal"].get("mean_m", float("nan")), pm["weighted"].get("mean_m", float("nan"))
        ref = PAPER_TRACKING.get(trailer, {})
        paper_w = ref.get("weighted", {}).get("mean_m", float("nan"))
        paper_n = ref.get("nominal", {}).get("mean_m", float("nan"))
        if wm < nm:
            out.append(
                one(
                    R.D_TRACK_BEATS,
                    trailer=trailer,
                    wm=fmt(wm, 4),
                    nm=fmt(nm, 4),
                    paper_w=f"{paper_w:.2f}",
                    paper_n=f"{paper_n:.2f}",
                )
            )
        else:
            out.append(one(R.D_TRACK_NOT_BEATS, trailer=trailer, wm=fmt(wm, 4), nm=fmt(nm, 4)))
        if math.isfinite(wm) and wm <= paper_w:
            gap = str(tdet.get(f"{trailer}/weighted", {}).get("gap", "none"))
            words = R.D_GAP_NONE_WORDS if gap == "none" else one(R.D_GAP_WORDS, gap=gap)
            out.append(
                one(R.D_TRACK_BELOW_PAPER, trailer=trailer, wm=fmt(wm), paper_w=f"{paper_w:.2f}", gap_words=words)
            )
        elif math.isfinite(wm) and wm > paper_w:
            out.append(one(R.D_TRACK_ABOVE_PAPER, trailer=trailer, wm=fmt(wm), paper_w=f"{paper_w:.2f}"))
    return out


# ---- transport and ablations ---------------------------------------------------------------------
def _transport(legs: object, machine: str) -> list[str]:
    if not isinstance(legs, list) or not legs:
        return []
    bad = [r for r in legs if R.failed(r) or not r.get("success") or r.get("collision")]
    out = [
        one(
            R.D_LEG_FAILED,
            leg=r.get("scenario", "?"),
            why=r.get("failure_reason") or r.get("error") or "see result.json",
        )
        for r in bad
    ]
    if not bad:
        out.append(one(R.D_LEGS_ALL_OK, n=len(legs)))
    meds = [r.get("mpc_ms", {}).get("median") for r in legs if isinstance(r.get("mpc_ms"), dict)]
    meds = [float(m) for m in meds if m is not None and math.isfinite(float(m))]
    if meds:
        out.append(one(R.D_MPC_TIME, median=f"{np.median(meds):.1f}", machine=machine, paper=f"{PAPER_MPC_MS:.0f}"))
    return out


def _ablations(ab: dict) -> list[str]:
    out = []
    for key, a, b, claim in R.D_ABL_CLAIMS:
        blk = ab.get(key)
        if not isinstance(blk, dict) or not isinstance(blk.get(a), dict) or not isinstance(blk.get(b), dict):
            continue
        ya, yb = blk[a].get("rmse_omega"), blk[b].get("rmse_omega")
        if not ya or not yb:
            continue
        out.append(
            one(
                R.D_ABL_TRAINING,
                key=key,
                n=len(ya),
                a=a,
                b=b,
                ya=f"{ya[-1]:.3f}",
                yb=f"{yb[-1]:.3f}",
                ya1=f"{ya[0]:.3f}",
                yb1=f"{yb[0]:.3f}",
                claim=claim,
                holds="holds" if ya[-1] < yb[-1] else "does NOT hold",
            )
        )
    nc = ab.get("n_c")
    if isinstance(nc, dict) and nc and "error" not in nc:
        best = {cond: min(curves, key=lambda k: float(np.nanmean(curves[k]))) for cond, curves in nc.items()}
        out.append(one(R.D_ABL_NC, best=", ".join(f"{v} ({c})" for c, v in best.items())))
    ro = ab.get("residual_off")
    if isinstance(ro, dict) and isinstance(ro.get("on"), dict) and isinstance(ro.get("off"), dict):
        on, off = ro["on"], ro["off"]
        if not R.failed(on) and not R.failed(off):
            delivered = off.get("success") and not off.get("collision")
            out.append(
                one(
                    R.D_RESIDUAL_OFF,
                    leg=ro.get("leg"),
                    off_ok=off.get("success"),
                    on_ok=on.get("success"),
                    off_clear=fmt(off.get("min_clearance_m"), 2),
                    on_clear=fmt(on.get("min_clearance_m"), 2),
                    verdict=R.D_RESIDUAL_OFF_ENOUGH if delivered else R.D_RESIDUAL_OFF_FAILS,
                )
            )
    return out
