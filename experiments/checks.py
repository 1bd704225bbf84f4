"""The paper's claims checked on the generalization curves, as typed records for REPORT.md.

:func:`generalization_checks`: weighted <= nominal at every step, f + e < f at step 1, the
crossover step of f + e with f. :func:`must_show_generalization`: the same claims against the
bootstrap noise of the curve differences (``meta.details.generalization.<cond>.noise``), and the
adaptive weighting against the better of f and f + e.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .metrics import dominates, first_crossing
from .records import Curves
from .registry import CONDITIONS


def curves_of(entry: object) -> Curves | None:
    """The curves of one ``metrics.json`` generalization entry; None for an error / unavailable one."""
    if not isinstance(entry, dict) or "nominal" not in entry:
        return None
    return Curves(entry["nominal"], entry["unweighted"], entry["weighted"], entry.get("adaptive"))


def all_curves(gen: object) -> dict[str, Curves]:
    """Every condition of the generalization section that has curves, in file order."""
    if not isinstance(gen, dict):
        return {}
    return {c: cv for c, e in gen.items() if (cv := curves_of(e)) is not None}


@dataclass(frozen=True)
class GeneralizationCheck:
    weighted_le_nominal: bool
    weighted_worse_steps: list[int]
    unweighted_beats_nominal_step1: bool
    crossover_step: int | None  # first step where f + e stops beating f
    n_c: int
    gain_step1_pct: float
    weighted_max_excess_pct: float


def generalization_checks(gen: dict, n_c: int) -> dict[str, GeneralizationCheck]:
    """Per condition: weighted <= nominal everywhere, f+e < f at step 1, crossover step of f+e vs f."""
    out = {}
    for cond, cv in all_curves(gen).items():
        nom, unw, wei = (np.asarray(v, dtype=float) for v in (cv.nominal, cv.unweighted, cv.weighted))
        ok, bad = dominates(wei, nom, rel_tol=0.0, abs_tol=1e-12)
        out[cond] = GeneralizationCheck(
            weighted_le_nominal=ok,
            weighted_worse_steps=bad,
            unweighted_beats_nominal_step1=bool(unw[0] < nom[0]),
            crossover_step=first_crossing(unw, nom),
            n_c=n_c,
            gain_step1_pct=float(100.0 * (1.0 - wei[0] / nom[0])) if nom[0] > 0 else float("nan"),
            weighted_max_excess_pct=float(100.0 * np.max((wei - nom) / nom)) if np.all(nom > 0) else float("nan"),
        )
    return out


@dataclass(frozen=True)
class MustShow:
    """One condition's noise-aware checks; the noise-based fields are None without noise records."""

    trained: bool
    adaptive_ratio_max: float  # max over k of adaptive / min(nominal, f + e) (target <= 1.05)
    adaptive_ratio_argmax_k: int | None
    adaptive_le_105: bool
    weighted_minus_nominal_max_z: float | None = None
    weighted_le_nominal_noise: bool | None = None  # weighted - nominal <= 2 sd at every k
    weighted_worse_steps_noise: list[int] | None = None
    fe_minus_f_k1_5: list[float] | None = None
    fe_minus_f_sd_k1_5: list[float] | None = None
    fe_beats_f_k1_5: bool | None = None  # f - (f + e) > 2 sd at every k = 1..5
    adaptive_minus_best_max_z: float | None = None


def _must_show(cond: str, cv: Curves, noise: dict) -> MustShow:
    nom = np.asarray(cv.nominal, dtype=float)
    unw = np.asarray(cv.unweighted, dtype=float)
    ada = np.asarray(cv.adaptive if cv.adaptive is not None else [np.nan] * nom.size, dtype=float)
    ratio = ada / np.minimum(nom, unw)
    finite = bool(np.isfinite(ratio).any())
    ratio_max = float(np.nanmax(ratio)) if finite else float("nan")
    kw: dict = {}
    if wn := noise.get("weighted_minus_nominal"):
        diff, sd = np.asarray(wn["diff"]), np.asarray(wn["sd"])
        kw["weighted_minus_nominal_max_z"] = float(np.nanmax(diff / np.where(sd > 0, sd, np.nan)))
        kw["weighted_le_nominal_noise"] = bool(np.all(diff <= 2.0 * sd))
        kw["weighted_worse_steps_noise"] = [int(k) + 1 for k in np.where(diff > 2.0 * sd)[0]]
    if un := noise.get("unweighted_minus_nominal"):
        diff, sd = np.asarray(un["diff"])[:5], np.asarray(un["sd"])[:5]
        kw["fe_minus_f_k1_5"] = diff.tolist()
        kw["fe_minus_f_sd_k1_5"] = sd.tolist()
        kw["fe_beats_f_k1_5"] = bool(np.all(-diff > 2.0 * sd))
    if an := noise.get("adaptive_minus_best"):
        diff, sd = np.asarray(an["diff"]), np.asarray(an["sd"])
        kw["adaptive_minus_best_max_z"] = float(np.nanmax(diff / np.where(sd > 0, sd, np.nan)))
    return MustShow(
        trained=CONDITIONS[cond].trained if cond in CONDITIONS else False,
        adaptive_ratio_max=ratio_max,
        adaptive_ratio_argmax_k=int(np.nanargmax(ratio)) + 1 if finite else None,
        adaptive_le_105=bool(ratio_max <= 1.05),
        **kw,
    )


def must_show_generalization(gen: dict, details: dict) -> dict[str, MustShow]:
    """Per condition, from the curves and their bootstrap noise (``details[cond]["noise"]``)."""
    return {cond: _must_show(cond, cv, details.get(cond, {}).get("noise", {})) for cond, cv in all_curves(gen).items()}
