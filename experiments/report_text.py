"""The prose of ``REPORT.md``: one :class:`string.Template` per paragraph, table row or bullet, and
the small formatters the render functions fill them with. The render functions
(:mod:`experiments.report`, :mod:`experiments.report_discussion`) compute the values; the words
live here."""

from __future__ import annotations

import math
from string import Template
from typing import Any

T = Template


def render(t: Template, **values: Any) -> list[str]:
    """The template's lines with ``values`` substituted (every ``$name`` must be given)."""
    return t.substitute(values).split("\n")


def one(t: Template, **values: Any) -> str:
    """A one-line template, substituted."""
    return t.substitute(values)


def fmt(x: Any, nd: int = 3) -> str:
    """A number with ``nd`` decimals; "n/a" for None, NaN, inf or anything not a number."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "n/a"
    return "n/a" if not math.isfinite(v) else f"{v:.{nd}f}"


def ranges(steps: list[int]) -> str:
    """[1, 2, 3, 7] -> '1-3, 7'."""
    if not steps:
        return ""
    out, start, prev = [], steps[0], steps[0]
    for k in [*steps[1:], None]:
        if k is not None and k == prev + 1:
            prev = k
            continue
        out.append(f"{start}-{prev}" if prev > start else f"{start}")
        if k is not None:
            start = prev = k
    return ", ".join(out)


def failed(r: Any) -> bool:
    """A task-failure entry ``{"error": ...}`` (a run result also has an "error" key, empty on success)."""
    return (
        isinstance(r, dict) and bool(r.get("error")) and "success" not in r and "nominal" not in r and "mean_m" not in r
    )


def yes_no(b: Any) -> str:
    return "yes" if b else "no"


# ---- header --------------------------------------------------------------------------------------
TITLE = T("""# trailer-twin: the paper's experiments in the twin

Model: `$model` · reduced: $reduced · machine: $machine · wall time: $wall s · written $date
""")
REDUCED = T("""\
**Reduced run**: a pipeline check (`--reduced`, part of `make test`), not the paper's numbers; it cut: $cuts.
""")
PREAMBLE = T("""\
Reproduces Sec. VI-C and VI-D of "A Universal Vehicle-Trailer Navigation System with Neural
Kinematics and Online Residual Learning" in the MuJoCo twin. All numbers below are in
`metrics.json`; the resolved configuration is in `eval_config.json`.
""")
NOT_RUN = T("""**Not run:** $error
""")

# ---- 1. generalization ---------------------------------------------------------------------------
GEN_TITLE = T("""## 1. Generalization (paper Sec. VI-C, Fig. 'generalization')
""")
GEN_INTRO = T("""\
RMSE of omega_zeta [rad/s] of the rolling prediction at selected steps. The paper shows these
curves as plots only (no numbers), so the comparison is against its qualitative claims:
the weighted model is never worse than nominal; f + e beats f at short horizons and the
crossover of f + e with f falls near n_c = $n_c.""")
GEN_WARMUP = T("""
Scored from tick $start on: the ticks before are the online residual's warm-up (driven and learned from,
not scored), as in navigation, where the residual has been learning since the robot set off
(EvalConfig.score_from_tick). Scored over the whole course instead, k = 1 / k = N:

| condition | nominal | f + e | weighted | adaptive |
|---|---|---|---|---|""")
GEN_WARMUP_ROW = T("| $cond | $cells |")
GEN_UNAVAILABLE_ROW = T("| $cond | not available in this twin: $reason |")
GEN_ERROR_ROW = T("| $cond | error: $error |")
GEN_CURVE_ROW = T("| $cond | $model | $cells |")
GEN_CHECKS_HEAD = T("""
| condition | weighted <= nominal at every step | worst weighted / nominal - 1 | f+e < f at k=1 | f+e/f \
crossover step | weighted gain at k=1 |
|---|---|---|---|---|---|""")
GEN_CHECKS_ROW = T("| $cond | $wl | $excess % | $beats | $crossover | $gain % |")
GEN_WORSE_STEPS = T("no (steps $steps)")
GEN_NO_CROSSOVER = "none (f+e better to N)"
GEN_FIGURE = T("""
![generalization](generalization.png)
""")
MUST_SHOW_HEAD = T("""\
**Must show (noise-aware).** Noise of a curve difference at step k: paired moving-block bootstrap over the
scored windows (blocks of $block consecutive ticks, $reps resamples, the same blocks for every model), sd = bootstrap
standard deviation of the RMSE difference; 'within noise' = difference <= 2 sd. adaptive / best = max over
k of adaptive / min(f, f + e) (target <= 1.05). f + e beats f at k = 1..5: f - (f + e) > 2 sd at each of them.

| condition | weighted <= nominal within noise | max (w - f) / sd | adaptive / best (worst k) | \
adaptive <= 1.05 best | f + e beats f by > 2 sd, k = 1..5 | (f - (f+e)) / sd at k = 1, 5 |
|---|---|---|---|---|---|---|""")
MUST_SHOW_ROW = T("| $cond | $wl | $wz | $ratio (k = $argmax) | $le105 | $fe | $zs |")
MUST_SHOW_WORSE = T("no (k = $steps)")
MUST_SHOW_UNAVAILABLE_ROW = T("| $cond | not available: $reason | | | | | |")
GAP_GEN_HEAD = T("""\
**With and without the reality gap.** The curves above ran on the evaluation twin with the gap profile `$gap`; \
the same drives on the gap-free training twin beside them (gap / gap-free). f + e beats f: by > 2 sd at every \
k = 1..5 (the noise-aware check above); crossover: the first step where f + e stops beating f (paper: n_c = $n_c).

| condition | f, k=1 rad/s | f + e, k=1 rad/s | f + e beats f, k = 1..5 | crossover step |
|---|---|---|---|---|""")
GAP_GEN_ROW = T("| $cond | $f | $fe | $beats | $cross |")
GAP_NO_CROSSOVER = "none"
GAP_GEN_SUMMARY = T("""
With the gap (`$gap`), f + e beats f by > 2 sd at k = 1..5 in $n_gap of $n conditions ($which_gap); gap-free in \
$n_free of $n_f ($which_free).
""")

# ---- 2. tracking ---------------------------------------------------------------------------------
TRACK_TITLE = T("""## 2. Trailer tracking of a figure-8 (paper Table I)
""")
TRACK_INTRO = T("""\
Trailer position error [m]: distance of the true trailer point x_r to the figure-8 over one lap.
The MPC's reference is sampled along the path from the trailer's projection at the reference
speed each tick; 'lap' says whether the lap was finished and in what time (nominal time in brackets).

Error sources: $sources (twin.latency ErrorSources.robot(); eval_config.json 'errors'). ratio = ours mean / paper mean.

| trailer | model | paper mean | paper std | paper max | ours mean | ours std | ours max | ratio | lap | MPC \
median ms |
|---|---|---|---|---|---|---|---|---|---|---|""")
TRACK_SOURCES = T("$errors (compensation $compensation)")
TRACK_ERROR_ROW = T("| $trailer | $model | $p_mean | $p_std | $p_max | error: $error | | | |")
TRACK_ROW = T("| $trailer | $model | $p_mean | $p_std | $p_max | $mean | $std | $max | $ratio | $lap | $mpc |")
TRACK_LAP = T("$done $time s ($nominal s)")
TRACK_NOT_FINISHED = T("NOT finished ($pct %)")
ERRSRC_HEAD = T("""\
**What each error source contributes** (same lap, one group of twin.latency.ErrorSources switched off \
at a time; 'all_off' = the ideal lock-step twin; 'no_compensation' = all on, the stack's latency \
compensation off; 'no_servo_compensation' = the delays compensated, the steering servo's lag not). \
Mean / max trailer error [m]:

| run | variant | mean m | max m | mean vs all on | lap |
|---|---|---|---|---|---|""")
ERRSRC_ERROR_ROW = T("| $key | $name | error: $error | | | |")
ERRSRC_ROW = T("| $key | $name | $mean | $max | $rel | $lap |")
TRACK_FIGURE = T("![tracking $trailer](tracking_$trailer.png)")
GAP_TRACK_HEAD = T("""\
**Table I with and without the reality gap.** The rows above ran on the evaluation twin with the gap profile \
`$gap` (twin.gap: a trailer specimen drawn from the seed, never seen by the nominal model, which was trained on \
gap-free twins); the gap-free run is the same lap on the training twin. Trailer error [m], mean / std / max:

| trailer | model | paper mean | paper std | paper max | gap mean | gap std | gap max | gap-free mean | \
gap-free std | gap-free max |
|---|---|---|---|---|---|---|---|---|---|---|""")
GAP_TRACK_ROW = T("| $trailer | $model | $paper | $gap | $free |")
GAP_GAIN_HEAD = T("""
Each model's gain over nominal (1 - its mean error / the nominal's), the paper's real robot beside the twin with \
the gap profile `$gap` and gap-free:

| trailer | model | paper | gap | gap-free |
|---|---|---|---|---|""")
GAP_GAIN_ROW = T("| $trailer | $model | $paper | $gap | $free |")
GAP_EFFECT_HEAD = T("""\
**What each gap mechanism contributes** (the same lap on the `$gap` specimen with one mechanism of twin.gap \
switched off at a time, the others as drawn; 'all_on' = the Table I run, 'gap_free' = the training twin). \
drop = all on - this run's mean [m]; share = drop / (all on - gap-free): the part of the gap's added error that \
this mechanism carries (the shares need not sum to 100 %: the mechanisms interact, and a lap's error has run-to-run \
scatter of its own); 'n/a' where the whole gap moves that lap's mean by less than 5 % of the gap-free one:

| run | variant | mean m | max m | drop m | share | lap |
|---|---|---|---|---|---|---|""")
GAP_EFFECT_ROW = T("| $key | $name | $mean | $max | $drop | $share | $lap |")

# ---- 3. transport and regression -----------------------------------------------------------------
TRANSPORT_TITLE = T("""## 3. Transport legs (paper Sec. VI-D)
""")
TRANSPORT_TALLY = T("""\
Paper: $paper_ok/$paper_n legs delivered without collisions. Ours: **$ok/$n** (collision and clearance are the \
twin's ground truth).
""")
TRANSPORT_CUT = T("""\
Reduced run: every leg was cut to $cut s, so `time_limit` here is the cut, not the leg's outcome; `make evaluate` \
drives each leg to its own limit.
""")
TRANSPORT_HEAD = T("""\
| leg | trailer | payload kg | success | collision | jackknife | min clearance m | time s | goal error m | \
path m | MPC median/p99 ms | s_e = 1 fraction |
|---|---|---|---|---|---|---|---|---|---|---|---|""")
TRANSPORT_ERROR_ROW = T("| $leg | error: $error |")
TRANSPORT_ROW = T(
    "| $leg | $trailer | $payload | $success | $collision | $jackknife | $clearance | $time | $goal | $path | "
    "$mpc_median/$mpc_p99 | $s_e |"
)
TRANSPORT_FIGURES = T("![omega $leg](transport_${leg}_omega.png) ![controls $leg](transport_${leg}_controls.png)")
REGRESSION_HEAD = T("""## 3b. Navigation regression courses (error sources on)

Delivered without collision or jackknife: **$ok/$n**.

| course | trailer | payload kg | success | collision | jackknife | failure | min clearance m | time s |
|---|---|---|---|---|---|---|---|---|""")
REGRESSION_ERROR_ROW = T("| $course | error: $error | | | | | | | |")
REGRESSION_ROW = T(
    "| $course | $trailer | $payload | $success | $collision | $jackknife | $failure | $clearance | $time |"
)

# ---- 4. ablations --------------------------------------------------------------------------------
ABL_TITLE = T("""## 4. Ablations
""")
ABL_NONE = T("""Not run (reduced evaluation or `--no-ablations`).
""")
ABL_NC_HEAD = T("""\
**Cut-off step n_c of eq. 8** (same drives as Sec. 1): mean RMSE of omega_zeta over steps 1..N [rad/s].

| condition | $names |
|---|$rule""")
ABL_NC_ROW = T("| $cond | $cells |")
ABL_TRAINING_TITLES = {
    "loss": "Training loss: rolling (Alg. 1) vs single-step",
    "history": "History: n_f = 3 vs n_f = 0",
}
ABL_TRAINING_HEAD = T("""\
**$title** (rolling RMSE of omega_zeta on the held-out test trajectories, `training eval`):
""")
ABL_NOT_RUN = T("""Not run: $error
""")
ABL_TRAINING_TABLE = T("""| variant | k=1 | k=10 | k=30 | mean | note |
|---|---|---|---|---|---|""")
ABL_TRAINING_ERROR_ROW = T("| $name | error: $error | | | | |")
ABL_TRAINING_ROW = T("| $name | $k1 | $k10 | $k30 | $mean | $note |")
ABL_RESIDUAL_HEAD = T("""**Residual off** (transport leg $leg, `--residual off` vs on):
""")
ABL_RESIDUAL_TABLE = T("""| residual | success | collision | min clearance m | goal error m | time s |
|---|---|---|---|---|---|""")
ABL_RESIDUAL_ROW = T("| $name | $success | $collision | $clearance | $goal | $time |")
ABL_RESIDUAL_ERROR_ROW = T("| $name | error: $error | | | | |")

# ---- 5. payload sensitivity ----------------------------------------------------------------------
SENS_TITLE = T("""## 5. Payload sensitivity of the twin (`twin.sensitivity`)
""")
SENS_INTRO = T("""\
One fixed open-loop turning course per trailer, $heavy kg vs $light kg (flat floor, friction 0.8, no noise):
RMS differences of the hitch angle and the trailer yaw rate. 'before' is the same measurement on the
physics before the tow bar and the load-dependent castor laws (recorded); 'now' is this tree.
A measurement, not a target. Also in `payload_sensitivity.md` / `.json`.
""")

# ---- discussion ----------------------------------------------------------------------------------
DISCUSSION_TITLE = T("""## Discussion
""")
NOTHING_TO_COMPARE = "- Nothing to compare (no experiment produced numbers)."

# generalization
D_GEN_ALL_LE = "- Generalization: weighted <= nominal at every horizon in every condition, as in the paper."
D_GEN_COND = T("- $cond: mean RMSE over 1..N weighted $wei vs nominal $nom rad/s (weighted $better by $gain %)")
D_GEN_WORSE_TINY = T(
    "; weighted is worse than nominal at steps $steps by at most $excess %: equal within noise, but not strictly "
    "'never worse'"
)
D_GEN_WORSE = T(
    "; weighted is worse than nominal at steps $steps (by up to $excess %), so the paper's 'never worse' does not "
    "hold here"
)
D_GEN_K1 = T("; f + e vs f at k = 1: $unw vs $nom")
D_GEN_CROSSOVER = T("; f + e stops beating f at step $step")
D_GEN_NO_CROSSOVER = "; f + e beats f up to N"
D_GEN_S_E = T("; s_e = 1 in $pct % of the ticks")
D_GEN_VS_TRUE = T(
    "- Scored against the twin's ground-truth omega instead of the measured one, f + e is still worse than f at "
    "k = 1 in $conds: the one-step loss is not an artefact of sensor noise in the target."
)
D_GEN_WORSE_K1 = T(
    "- Where f + e is worse than f at k = 1 ($conds), the residual is still switched on most of the time: s_e "
    "(eq. 8) compares rolling MSEs over the last n_e = $n_e ticks, and there the residual helps with the drift of "
    "the rolled-out omega while it hurts the next step (compare the mid-horizon columns of the table). Probable "
    "cause of the one-step loss (not verified in isolation): the residual is refitted every tick on only the last "
    "n_t = $n_t ticks of measured (noisy) states, so it partly fits noise and the regime of the previous turn; this "
    "is a property of the online learner's settings (training.residual.ResidualConfig: lr, steps per tick), which "
    "the paper does not give."
)
D_GEN_SKILL = T(": f has little skill left there (RMSE of f at N $rmse vs std of omega_zeta $std rad/s)")
D_GEN_TAIL = T(
    "- $cond: the weighted model loses to f only after n_c = $n_c, where lambda_e = 0 and it is f rolled on from "
    "the states the residual corrected in the first $n_c steps$skill; the rollout from the corrected state ends up "
    "slightly further from the measurement than f's own, and eq. 8 has no term for that (n_e = 30 for the sigmas, "
    "or epsilon = 0.35, did not remove it)."
)
D_GEN_EARLY_CROSSOVER = T(
    "- The paper places the f + e / f crossover after step $paper_n_c (justifying n_c = $paper_n_c); in $conds it "
    "comes earlier, so in the twin a shorter cut-off would do as well (see the n_c ablation)."
)
# must show, adaptive weighting, error sources
D_MS_WEIGHTED = T("- Must show, weighted (eq. 8) <= nominal within noise at every k: $ok/$n conditions$not_ok.")
D_MS_NOT = T(" (not: $conds)")
D_MS_ADAPTIVE = T(
    "- Must show, adaptive <= 1.05 x min(f, f + e) at every k: $ok/$n conditions; worst ratio per condition $worst."
)
D_MS_FE = T(
    "- Must show, f + e beats f by more than 2 sd at k = 1..5: $ok/$n conditions$which; required for "
    "flight_case_heavy, payload_offcentre_high and luggage_cart: $required."
)
D_MS_REQUIRED = ("flight_case_heavy", "payload_offcentre_high", "luggage_cart")
D_ADAPTIVE_MEANS = T(
    "- $cond: mean RMSE over k adaptive $adaptive, eq. 8 $weighted, best of f / f + e per k $best rad/s."
)
D_TRACK_ADAPTIVE = T("- Tracking, $trailer: mean error $vals m$ratios.")
D_TRACK_RATIOS = T("; twin / paper: $ratios")
D_ERRSRC = T(
    "- Error sources, $key: mean error all on $on m, all off (ideal twin) $off m$nc$ns; change of the mean error "
    "with one group off (the compensation then uses the remaining delays): $rel. One lap per variant and one seed: "
    "differences of a few per cent are within the lap-to-lap variation (not estimated here)."
)
D_ERRSRC_NC = T(", compensation off $v m")
D_ERRSRC_NS = T(", servo lag not compensated $v m")
D_ERRSRC_FAR = (
    " The modelled delays do not make the twin's tracking error approach the robot's: they are not what separates "
    "the twin from Table I."
)
# tracking
D_TRACK_INCOMPLETE = T(
    "- Tracking, $trailer, $model: the lap was NOT finished ($why after $pct % of the path; max |hitch| $hitch rad, "
    "steering-rate RMS $rate rad/s); its error statistics cover only the driven part. "
)
D_TRACK_OTHER_FINISHED = T(
    "The same MPC, reference and trailer with the $other model finished the lap, so this model in eq. 7d is "
    "implicated; a probable mechanism (not verified in isolation): the optimiser exploits the residual's "
    "sensitivity to the inputs, learned from only the last 20 s of closed-loop data."
)
D_TRACK_BOTH_FAIL = (
    "Both models fail on this trailer, which points to the tracking set-up rather than the residual. What the runs "
    "show: the four-castor trailer sways, the MPC brakes to v = 0 once driving on would move the trailer point away "
    "from its reference, and it does not start again. Probable mechanism: at v = 0 the steering has no effect on the "
    "linearised prediction (its gradient vanishes), so the one-iteration RTI can only trade speed against a growing "
    "error and standing still stays locally optimal."
)
D_TRACK_NO_TABLE = T("- Tracking, $trailer: no Table I comparison (a lap was not finished, see above).")
D_TRACK_BEATS = T(
    "- Tracking, $trailer: weighted beats nominal ($wm vs $nm m mean), as in Table I ($paper_w vs $paper_n m)."
)
D_TRACK_NOT_BEATS = T("- Tracking, $trailer: weighted ($wm m) does NOT beat nominal ($nm m), unlike Table I.")
D_TRACK_BELOW_PAPER = T(
    "- Tracking, $trailer: our errors are below the paper's ($wm vs $paper_w m weighted). Expected in sim-to-sim: "
    "the nominal model was trained on the simulated physics it is tested on, $gap_words, and the figure-8 size "
    "and speed (ours: eval_config.json) are not given in the paper."
)
D_GAP_NONE_WORDS = "with no reality gap (the evaluation twin is the training twin)"
D_GAP_WORDS = T("less the reality gap of one drawn specimen of the `$gap` profile (twin.gap)")
D_TRACK_ABOVE_PAPER = T("- Tracking, $trailer: our weighted mean error $wm m is above the paper's $paper_w m.")
# transport and ablations
D_LEG_FAILED = T("- Transport, $leg: not delivered collision-free ($why; run.mcap / run.rrd in transport/).")
D_LEGS_ALL_OK = T(
    "- Transport: all $n legs delivered with zero collisions and no jackknife (twin ground truth), as in the paper."
)
D_MPC_TIME = T(
    "- MPC solve time: median $median ms per solve over the legs (CasADi-generated C, condensed dense QP, one RTI "
    "iteration, on $machine, sharing the CPU with the other experiments) vs the paper's ~$paper ms with ACADOS on "
    "an i7-1165G7."
)
D_ABL_CLAIMS = (
    ("loss", "rolling_nf3", "single_nf3", "the rolling loss (Alg. 1) beats single-step training at long horizons"),
    ("history", "rolling_nf3", "rolling_nf0", "the n_f = 3 history beats the latest frame alone"),
)
D_ABL_TRAINING = T(
    "- Ablation $key: at k = $n $a $ya vs $b $yb rad/s (k = 1: $ya1 vs $yb1); the paper's premise that $claim "
    "$holds here."
)
D_ABL_NC = T("- Ablation n_c: lowest mean RMSE over the horizon with n_c = $best; 'unweighted' = f + e at every step.")
D_RESIDUAL_OFF = T(
    "- Residual off on $leg: success $off_ok (on: $on_ok), min clearance $off_clear m (on: $on_clear m). $verdict"
)
D_RESIDUAL_OFF_ENOUGH = "In the twin the nominal model alone is enough for this leg."
D_RESIDUAL_OFF_FAILS = "Without the residual the leg fails, as the paper's argument predicts."
