"""REPORT.md's reality-gap paragraphs: the runs on the evaluation twin's gap profile (the main sections) beside the
gap-free companion (``metrics.json`` ``gap_free``), and the share of each gap mechanism in the tracking error
(``ablations.gap_effects``). Every number is computed from ``metrics.json``; the words are in
:mod:`experiments.report_text`."""

from __future__ import annotations

from . import report_text as R
from .checks import generalization_checks, must_show_generalization
from .config import PAPER_TRACKING
from .report_text import fmt, one, render

_MODELS = ("nominal", "weighted", "adaptive")
SHARE_MIN_REL = 0.05  # a mechanism's share is given where the whole gap moves the lap's mean by >= 5 % of gap-free


def _gap_name(metrics: dict) -> str:
    return str(metrics.get("meta", {}).get("gap", "none"))


def _free_details(metrics: dict, section: str) -> dict:
    return metrics.get("meta", {}).get("details", {}).get("gap_free", {}).get(section, {})


def _errors_cells(e: object) -> str:
    if not isinstance(e, dict) or "mean_m" not in e:
        err = e.get("error", "not run") if isinstance(e, dict) else "not run"
        return f"{err} | | "
    return f"{fmt(e['mean_m'])} | {fmt(e['std_m'])} | {fmt(e['max_m'])}"


def _gain(per_model: object, model: str) -> float | None:
    """100 (1 - model mean / nominal mean): the model's gain over nominal on the lap, None where not both ran."""
    if not isinstance(per_model, dict):
        return None
    a, b = per_model.get(model), per_model.get("nominal")
    if not (isinstance(a, dict) and isinstance(b, dict) and "mean_m" in a and "mean_m" in b and b["mean_m"] > 0):
        return None
    return 100.0 * (1.0 - float(a["mean_m"]) / float(b["mean_m"]))


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x if round(x) else 0.0:+.0f} %"  # no "-0 %"


def gap_tracking_lines(metrics: dict) -> list[str]:
    """Table I on the gap profile beside the gap-free run and the paper's, and each model's gain over nominal."""
    free = metrics.get("gap_free")
    if not isinstance(free, dict) or not free.get("tracking"):
        return []
    tr, ftr = metrics.get("tracking", {}), free.get("tracking", {})
    lines = render(R.GAP_TRACK_HEAD, gap=_gap_name(metrics))
    for trailer in [t for t in tr if isinstance(tr[t], dict)]:
        for model in _MODELS:
            if model not in tr[trailer] and model not in ftr.get(trailer, {}):
                continue
            paper = PAPER_TRACKING.get(trailer, {}).get(model)
            lines.append(
                one(
                    R.GAP_TRACK_ROW,
                    trailer=trailer,
                    model=model,
                    paper=_errors_cells(paper) if paper else "n/a | | ",
                    gap=_errors_cells(tr[trailer].get(model)),
                    free=_errors_cells(ftr.get(trailer, {}).get(model)),
                )
            )
    lines += render(R.GAP_GAIN_HEAD, gap=_gap_name(metrics))
    for trailer in [t for t in tr if isinstance(tr[t], dict)]:
        for model in ("weighted", "adaptive"):
            if model not in tr[trailer]:
                continue
            lines.append(
                one(
                    R.GAP_GAIN_ROW,
                    trailer=trailer,
                    model=model,
                    paper=_pct(_gain(PAPER_TRACKING.get(trailer), model)),
                    gap=_pct(_gain(tr[trailer], model)),
                    free=_pct(_gain(ftr.get(trailer), model)),
                )
            )
    return [*lines, ""]


def gap_effect_lines(metrics: dict) -> list[str]:
    """The lap with each gap mechanism off: its mean error, and its share of the gap's whole effect."""
    abl = metrics.get("ablations", {}).get("gap_effects")
    if not isinstance(abl, dict) or not abl:
        return []
    lines = render(R.GAP_EFFECT_HEAD, gap=_gap_name(metrics))
    for key, runs in abl.items():
        on = runs.get("all_on", {}).get("mean_m")
        free = runs.get("gap_free", {}).get("mean_m")
        whole = on - free if isinstance(on, float) and isinstance(free, float) else None
        if whole is not None and isinstance(free, float) and abs(whole) < SHARE_MIN_REL * free:
            whole = None  # the gap hardly moves this lap: a share of it would be a ratio of scatter
        for name, r in runs.items():
            if R.failed(r):
                lines.append(one(R.ERRSRC_ERROR_ROW, key=key, name=name, error=r["error"]))
                continue
            drop = on - r["mean_m"] if isinstance(on, float) else None
            share = (
                "" if name in ("all_on", "gap_free") or drop is None or not whole else f"{100.0 * drop / whole:+.0f} %"
            )
            lines.append(
                one(
                    R.GAP_EFFECT_ROW,
                    key=key,
                    name=name,
                    mean=fmt(r.get("mean_m")),
                    max=fmt(r.get("max_m")),
                    drop="" if name == "all_on" or drop is None else f"{drop:+.4f}",
                    share=share,
                    lap="done" if r.get("completed") else "NOT finished",
                )
            )
    return [*lines, ""]


def gap_generalization_lines(metrics: dict, n_c: int) -> list[str]:
    """Per condition, on the gap profile and gap-free: k = 1 errors, f + e beating f at k = 1..5 by > 2 sd, and
    the crossover step of f + e with f (the paper's n_c)."""
    free = metrics.get("gap_free")
    if not isinstance(free, dict) or not free.get("generalization"):
        return []
    gen, fgen = metrics.get("generalization", {}), free["generalization"]
    details = metrics.get("meta", {}).get("details", {}).get("generalization", {})
    ms, fms = (
        must_show_generalization(gen, details),
        must_show_generalization(fgen, _free_details(metrics, "generalization")),
    )
    ck, fck = generalization_checks(gen, n_c), generalization_checks(fgen, n_c)
    lines = render(R.GAP_GEN_HEAD, gap=_gap_name(metrics), n_c=n_c)
    beats: dict[str, list[str]] = {"gap": [], "free": []}
    for cond in gen:
        if cond not in ck and cond not in fck:
            continue

        def k1(g: dict, model: str, cond: str = cond) -> str:
            e = g.get(cond)
            return fmt(e[model][0]) if isinstance(e, dict) and model in e else "n/a"

        cells = []
        for tag, m, c in (("gap", ms, ck), ("free", fms, fck)):
            fe = m[cond].fe_beats_f_k1_5 if cond in m else None
            if fe:
                beats[tag].append(cond)
            cells.append("n/a" if fe is None else R.yes_no(fe))
            x = c[cond].crossover_step if cond in c else None
            cells.append(str(x) if x is not None else (R.GAP_NO_CROSSOVER if cond in c else "n/a"))
        lines.append(
            one(
                R.GAP_GEN_ROW,
                cond=cond,
                f=f"{k1(gen, 'nominal')} / {k1(fgen, 'nominal')}",
                fe=f"{k1(gen, 'unweighted')} / {k1(fgen, 'unweighted')}",
                beats=f"{cells[0]} / {cells[2]}",
                cross=f"{cells[1]} / {cells[3]}",
            )
        )
    n = len([c for c in gen if c in ck])
    lines += render(
        R.GAP_GEN_SUMMARY,
        gap=_gap_name(metrics),
        n_gap=len(beats["gap"]),
        n=n,
        which_gap=", ".join(beats["gap"]) or "none",
        n_free=len(beats["free"]),
        n_f=len([c for c in fgen if c in fck]),
        which_free=", ".join(beats["free"]) or "none",
    )
    return lines
