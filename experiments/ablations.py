"""Experiment 4, ablations: training loss, history length, residual on/off; the n_c
ablation comes out of the generalization drive itself (runner).

* loss: the nominal MLP trained with the rolling loss of Alg. 1 vs teacher-forced single-step MSE;
* history: n_f = 3 (paper) vs n_f = 0 (latest frame only);
scored by the rolling RMSE of omega_zeta on the held-out test trajectories (what ``training eval``
computes). ``python -m training`` already trains both one-factor variants beside the main model
with the full budget and the same split, and stores their test RMSE in the checkpoint
(``model.json`` metrics ``test`` / ``ablations``): those are reused when present. Otherwise
(e.g. a placeholder checkpoint) small variants are trained here with one quick budget, scored the
same way and on one generalization drive beyond the training distribution, and cached under
``<out>/ablation_models/<variant>/`` (reused while their config and dataset are unchanged).
* residual_off: one transport leg with ``--residual off`` beside the same leg with it on.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from nav.scenario import load_scenario
from training.checkpoint import load_nominal, read_checkpoint_info, save_nominal
from training.data import dataset_split, load_dataset, make_windows
from training.evaluate import rolling_rmse
from training.train import TrainConfig, train_nominal
from twin import gap as twin_gap
from twin.compose import build_spec
from twin.config import TwinConfig
from twin.latency import ErrorSources

from .config import EvalConfig
from .generalization import run_condition
from .registry import CONDITIONS
from .transport import leg_paths

# (variant name, TrainConfig overrides). Quick budget: stride-4 windows, <= 12 epochs, <= 40 s each
# (the paper-scale run uses every window and up to 30 epochs; the ablation compares like with like).
VARIANTS: tuple[tuple[str, dict], ...] = (
    ("rolling_nf3", {"loss": "rolling", "n_f": 3}),
    ("single_nf3", {"loss": "single", "n_f": 3}),
    ("rolling_nf0", {"loss": "rolling", "n_f": 0}),
)
QUICK: dict = {"window_stride": 4, "max_epochs": 12, "time_budget_s": 40.0, "threads": 1}
GEN_CONDITION = "flight_case_heavy"  # the hardest beyond-training condition of Sec. 1


def _train_or_load(name: str, overrides: dict, data_path: Path, out: Path, cfg: EvalConfig, log):
    quick = dict(QUICK)
    if cfg.ablation_epochs is not None:
        quick["max_epochs"] = int(cfg.ablation_epochs)
    tcfg = TrainConfig.from_dict(quick | overrides | {"seed": cfg.seed})
    key = {"train_config": tcfg.to_dict(), "data": str(data_path), "data_mtime": data_path.stat().st_mtime}
    mdir = out / "ablation_models" / name
    keyfile = mdir / "ablation_key.json"
    if keyfile.exists() and json.loads(keyfile.read_text()) == json.loads(json.dumps(key)):
        log(f"  ablation {name}: reusing cached model {mdir}")
        return load_nominal(mdir), None, tcfg
    t0 = time.perf_counter()
    ds = load_dataset(data_path, tcfg.n_f, tcfg.N)
    res = train_nominal(ds, tcfg)
    save_nominal(res.model, mdir, {"training": tcfg.to_dict(), "metrics": res.metrics})
    keyfile.write_text(json.dumps(key))
    log(f"  ablation {name}: trained in {time.perf_counter() - t0:.1f} s ({res.metrics.get('epochs_run')} epochs)")
    return res.model, res.metrics, tcfg


def _test_rmse(model, data_path: Path, seed: int) -> dict:
    ds = load_dataset(data_path, model.n_f, model.horizon)
    split = dataset_split(ds, (0.8, 0.1, 0.1), seed)  # the very split training used (stratified)
    test = [t for t in ds.trajectories if t.id in set(split.test)]
    w = make_windows(test, model.n_f, model.horizon, 1)
    return {"rmse_omega": [float(v) for v in rolling_rmse(model, w)], "windows": int(w.shape[0])}


def _gen_curves(model, cfg: EvalConfig) -> dict:
    cond = CONDITIONS[GEN_CONDITION]
    run = run_condition(cond, model, dataclasses.replace(cfg, n_c_ablation=(cfg.n_c,)))
    return {"nominal": run.rmse["nominal"], "weighted": run.rmse["weighted"]}


def from_checkpoint(model_dir: Path) -> dict | None:
    """``{"loss": ..., "history": ...}`` from the training run's own ablations, or None if absent."""
    m = read_checkpoint_info(model_dir).get("metrics") or {}
    test, abl = m.get("test"), m.get("ablations") or {}
    if not test or "rmse_omega" not in test:
        return None
    by_kind = {}
    for name, a in abl.items():
        if isinstance(a, dict) and "rmse_omega" in a:
            by_kind[(a.get("loss"), int(a.get("n_f", -1)))] = a | {"variant": name}
    main_cfg = (read_checkpoint_info(model_dir).get("training") or {}).get("config") or {}
    main_key = (main_cfg.get("loss", "rolling"), int(main_cfg.get("n_f", 3)))
    main = {
        "rmse_omega": test["rmse_omega"],
        "windows": test.get("windows"),
        "note": f"main model {model_dir} (loss={main_key[0]}, n_f={main_key[1]})",
    }

    def entry(a: dict) -> dict:
        return {
            "rmse_omega": a["rmse_omega"],
            "note": f"training ablation '{a['variant']}' (loss={a.get('loss')}, n_f={a.get('n_f')}), same split",
            "train_wall_s": a.get("train_wall_s"),
        }

    loss = {"rolling_nf3": main}
    hist = {"rolling_nf3": main}
    if ("single", 3) in by_kind:
        loss["single_nf3"] = entry(by_kind[("single", 3)])
    if ("rolling", 0) in by_kind:
        hist["rolling_nf0"] = entry(by_kind[("rolling", 0)])
    if len(loss) < 2 and len(hist) < 2:
        return None
    return {"loss": loss, "history": hist, "source": f"{model_dir}/model.json metrics (python -m training)"}


def _data_path(cfg: EvalConfig) -> Path:
    data_path = Path(cfg.ablation_data)
    if not data_path.exists():
        raise FileNotFoundError(f"{data_path}: ablation dataset missing (run `make datagen`)")
    return data_path


def variant_entry(name: str, overrides: dict, out: Path, cfg: EvalConfig, log) -> dict:
    """Train (or reuse) one variant; its test-set rolling RMSE and one generalization drive."""
    data_path = _data_path(cfg)
    model, _, tcfg = _train_or_load(name, overrides, data_path, out, cfg, log)
    entry = _test_rmse(model, data_path, cfg.seed)
    entry["note"] = f"loss={tcfg.loss}, n_f={tcfg.n_f}, quick budget"
    entry["generalization_" + GEN_CONDITION] = _gen_curves(model, cfg)
    return entry


def shipped_entry(model, model_dir: Path, cfg: EvalConfig) -> dict:
    return _test_rmse(model, _data_path(cfg), cfg.seed) | {"note": f"shipped model {model_dir}, full budget"}


def assemble(variants: dict[str, dict], shipped: dict) -> dict:
    """``{"loss": {...}, "history": {...}}`` from the per-variant entries."""
    loss: dict[str, dict] = {k: variants[k] for k in ("rolling_nf3", "single_nf3") if k in variants}
    loss["shipped"] = shipped
    hist = {k: variants[k] for k in ("rolling_nf3", "rolling_nf0") if k in variants}
    return {"loss": loss, "history": hist}


def residual_leg(cfg: EvalConfig) -> Path:
    """The leg used for the residual-off ablation: the flight case's (bumpy), else the first."""
    legs = leg_paths(dataclasses.replace(cfg, reduced=False))
    if not legs:
        raise FileNotFoundError(f"no transport scenarios match {cfg.legs_glob}")
    return next((p for p in legs if load_scenario(p).trailer == "flight_case"), legs[0])


def error_source_variants(cfg: EvalConfig) -> list[tuple[str, EvalConfig]]:
    """The error-source ablation of tracking (twin.latency): ``no_<group>`` for each group of
    ErrorSources.GROUPS (that group off, the rest on), ``all_off`` (the ideal twin) and
    ``no_compensation`` (all on, the stack's latency compensation off), ``no_servo_compensation`` (the delays
    compensated, the servo lag not). "all_on" is the tracking run."""
    out = [(f"no_{g}", dataclasses.replace(cfg, errors=cfg.errors.without(g))) for g in ErrorSources.GROUPS]
    out.append(("all_off", dataclasses.replace(cfg, errors=ErrorSources())))
    if cfg.latency_compensation:
        out.append(("no_compensation", dataclasses.replace(cfg, latency_compensation=False)))
        if cfg.servo_compensation and cfg.errors.steer_servo_tau_s > 0.0:
            out.append(("no_servo_compensation", dataclasses.replace(cfg, servo_compensation=False)))
    return out


def gap_effect_variants(cfg: EvalConfig, trailer: str) -> list[tuple[str, EvalConfig]]:
    """The gap-effect ablation of tracking (twin.gap): for each mechanism the evaluation profile switches on and
    the trailer has parts for, the config with that one off (the others drawn as before: each has its own random
    stream). "all_on" is the tracking run, "gap_free" its gap-free companion."""
    spec = build_spec(TwinConfig(trailer=trailer, lidar=False))
    return [
        (e, dataclasses.replace(cfg, gap=twin_gap.without(cfg.gap, e))) for e in twin_gap.active_effects(cfg.gap, spec)
    ]
