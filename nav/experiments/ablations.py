"""Experiment 4, ablations (issue 6): training loss, history length, residual on/off; the n_c
ablation comes out of the generalization drive itself (runner).

* loss: the nominal MLP trained with the rolling loss of Alg. 1 vs teacher-forced single-step MSE;
* history: n_f = 3 (paper) vs n_f = 0 (latest frame only);
both with the same reduced training budget on the same dataset and split, scored by the rolling
RMSE of omega_zeta on the held-out test trajectories (what ``training eval`` computes) and on one
generalization drive beyond the training distribution. Trained variants are cached under
``<out>/ablation_models/<variant>/`` with their config and reused when it matches.
* residual_off: one transport leg with ``--residual off`` beside the same leg with it on.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from .config import CONDITIONS, EvalConfig

# (variant name, TrainConfig overrides). Quick budget: stride-4 windows, <= 12 epochs, <= 45 s each
# (the paper-scale run uses every window and up to 30 epochs; the ablation compares like with like).
VARIANTS: tuple[tuple[str, dict], ...] = (
    ("rolling_nf3", {"loss": "rolling", "n_f": 3}),
    ("single_nf3", {"loss": "single", "n_f": 3}),
    ("rolling_nf0", {"loss": "rolling", "n_f": 0}),
)
QUICK: dict = {"window_stride": 4, "max_epochs": 12, "time_budget_s": 45.0}
GEN_CONDITION = "flight_case_heavy"  # the hardest beyond-training condition of Sec. 1


def _train_or_load(name: str, overrides: dict, data_path: Path, out: Path, cfg: EvalConfig, log):
    from training.checkpoint import load_nominal, save_nominal
    from training.data import load_dataset
    from training.train import TrainConfig, train_nominal

    quick = dict(QUICK)
    if cfg.ablation_epochs is not None:
        quick["max_epochs"] = int(cfg.ablation_epochs)
    tcfg = TrainConfig(**(quick | overrides | {"seed": cfg.seed}))
    key = {"train_config": tcfg.to_dict(), "data": str(data_path), "data_mtime": data_path.stat().st_mtime}
    mdir = out / "ablation_models" / name
    keyfile = mdir / "ablation_key.json"
    if keyfile.exists() and json.loads(keyfile.read_text()) == json.loads(json.dumps(key)):
        log(f"  ablation {name}: reusing cached model {mdir}")
        return load_nominal(mdir), None, tcfg
    t0 = time.perf_counter()
    ds = load_dataset(data_path, tcfg.n_f, tcfg.horizon)
    res = train_nominal(ds, tcfg)
    save_nominal(res.model, mdir, {"training": tcfg.to_dict(), "metrics": res.metrics})
    keyfile.write_text(json.dumps(key))
    log(f"  ablation {name}: trained in {time.perf_counter() - t0:.1f} s ({res.metrics.get('epochs_run')} epochs)")
    return res.model, res.metrics, tcfg


def _test_rmse(model, data_path: Path, seed: int) -> dict:
    from training.data import load_dataset, make_windows, split_ids
    from training.evaluate import rolling_rmse

    ds = load_dataset(data_path, model.n_f, model.horizon)
    split = split_ids(ds.ids(), (0.8, 0.1, 0.1), seed)
    test = [t for t in ds.trajectories if t.id in set(split.test)]
    w = make_windows(test, model.n_f, model.horizon, 1)
    return {"rmse_omega": [float(v) for v in rolling_rmse(model, w)], "windows": int(w.shape[0])}


def _gen_curves(model, cfg: EvalConfig) -> dict:
    from .generalization import run_condition

    cond = {c.name: c for c in CONDITIONS}[GEN_CONDITION]
    run = run_condition(cond, model, dataclasses.replace(cfg, n_c_ablation=(cfg.n_c,)))
    return {"nominal": run.rmse["nominal"], "weighted": run.rmse["weighted"]}


def model_ablations(model_dir: Path, shipped, cfg: EvalConfig, out: Path, log, errors) -> dict:
    data_path = Path(cfg.ablation_data)
    if not data_path.exists():
        raise FileNotFoundError(f"{data_path}: ablation dataset missing (run `make datagen`)")
    loss: dict = {}
    hist: dict = {}
    for name, ov in VARIANTS:
        try:
            model, _, tcfg = _train_or_load(name, ov, data_path, out, cfg, log)
            entry = _test_rmse(model, data_path, cfg.seed)
            entry["note"] = f"loss={tcfg.loss}, n_f={tcfg.n_f}, quick budget"
            try:
                entry["generalization_" + GEN_CONDITION] = _gen_curves(model, cfg)
            except Exception as exc:  # noqa: BLE001
                entry["generalization_" + GEN_CONDITION] = errors.record(f"ablations/{name}/generalization", exc)
        except Exception as exc:  # noqa: BLE001
            entry = errors.record(f"ablations/{name}", exc)
        if name in ("rolling_nf3", "single_nf3"):
            loss[name] = entry
        if name in ("rolling_nf3", "rolling_nf0"):
            hist[name] = entry
    try:
        shipped_entry = _test_rmse(shipped, data_path, cfg.seed) | {"note": f"shipped model {model_dir}, full budget"}
        loss["shipped"] = shipped_entry
    except Exception as exc:  # noqa: BLE001
        loss["shipped"] = errors.record("ablations/shipped", exc)
    return {"loss": loss, "history": hist}


def residual_off_ablation(model_dir: Path, cfg: EvalConfig, out: Path, log, errors, on_result: dict | None = None) -> dict:
    """The same leg with the residual off (and on, unless that run is given)."""
    from nav.scenario import load_scenario

    from .transport import leg_paths, run_leg

    legs = leg_paths(cfg)
    if not legs:
        raise FileNotFoundError(f"no transport scenarios match {cfg.legs_glob}")
    pick = next((p for p in legs if load_scenario(p).trailer == "flight_case"), legs[0])
    out_d: dict = {}
    if on_result is not None and "error" not in on_result:
        out_d["on"] = on_result
    else:
        try:
            out_d["on"] = run_leg(pick, model_dir, out, dataclasses.replace(cfg, rerun=False), residual=True, tag="_residual_on")
        except Exception as exc:  # noqa: BLE001
            out_d["on"] = errors.record("ablations/residual_on", exc)
    try:
        out_d["off"] = run_leg(pick, model_dir, out, dataclasses.replace(cfg, rerun=False), residual=False, tag="_residual_off")
    except Exception as exc:  # noqa: BLE001
        out_d["off"] = errors.record("ablations/residual_off", exc)
    out_d["leg"] = pick.stem
    log(f"  ablation residual off on {pick.stem}: success on={out_d['on'].get('success')} off={out_d['off'].get('success')}")
    return out_d


def run_ablations(model_dir: Path, model, cfg: EvalConfig, out: Path, log, errors, transport: list | None = None) -> dict:
    res: dict = {}
    try:
        res.update(model_ablations(Path(model_dir), model, cfg, out, log, errors))
    except Exception as exc:  # noqa: BLE001
        res["loss"] = res["history"] = errors.record("ablations/models", exc)
    on = None
    for r in transport or []:
        if isinstance(r, dict) and r.get("trailer") == "flight_case" and "error" not in r:
            on = r
    try:
        res["residual_off"] = residual_off_ablation(Path(model_dir), cfg, out, log, errors, on_result=on)
    except Exception as exc:  # noqa: BLE001
        res["residual_off"] = errors.record("ablations/residual_off", exc)
    return res
