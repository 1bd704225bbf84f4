"""``python -m training``: train the nominal model (+ ablations), evaluate, write the checkpoint."""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable
from pathlib import Path

from training.checkpoint import MODEL_JSON, CheckpointError, save_nominal
from training.data import file_sha256, load_dataset
from training.train import TrainConfig, TrainResult, train_nominal
from ttutil.outpath import OutputPathError, check_folder_writable, file_kind

TARGET_STEP1_OVER_STD = 0.1  # target: RMSE <= 0.1 std(omega) at step 1
TARGET_STEPN_OVER_STD = 0.5  # and <= 0.5 std at step N = 30


def check_output_dir(out_dir: str | os.PathLike, overwrite: bool = False) -> Path:
    """Fail before any work if ``out_dir`` could not take a checkpoint: not a folder, not writable,
    a non-empty folder that is not a checkpoint, or an existing checkpoint without ``overwrite``
    (``--out models/nominal`` must not silently replace the shipped model)."""
    out = Path(out_dir)
    kind = file_kind(out)
    if kind is not None:
        if kind != "folder":
            raise CheckpointError(f"{out}: exists and is not a folder (it is a {kind})")
        if (out / MODEL_JSON).is_file():
            if not overwrite:
                raise CheckpointError(f"{out} already holds a checkpoint; pass --overwrite to replace it")
        elif any(out.iterdir()):
            raise CheckpointError(f"{out}: folder is not empty and not a checkpoint; not overwritten")
    try:
        check_folder_writable(out.parent, out)
    except OutputPathError as exc:
        raise CheckpointError(str(exc)) from None
    return out


def ablation_configs(cfg: TrainConfig) -> dict[str, TrainConfig]:
    """The two one-factor ablations of ``cfg``: the other loss, and the other history length."""
    other_loss = "single" if cfg.loss == "rolling" else "rolling"
    other_nf = 0 if cfg.n_f > 0 else 3
    return {
        f"loss_{other_loss}": dataclasses.replace(cfg, loss=other_loss),
        f"n_f_{other_nf}": dataclasses.replace(cfg, horizon=cfg.horizon.replace(n_f=other_nf)),
    }


def _summary(res: TrainResult) -> dict:
    c = res.config
    return {
        "loss": c.loss,
        "n_f": c.n_f,
        "rmse_at": res.metrics["rmse_at"],
        "rmse_over_std_at": res.metrics["rmse_over_std_at"],
        "rmse_omega": res.metrics["rmse_omega"],
        "best_epoch": res.metrics["best_epoch"],
        "train_wall_s": res.wall_s,
    }


def comparisons(runs: dict[str, TrainResult]) -> dict:
    """Rolling vs single loss and history vs none, at step N, from the runs that exist."""

    def at_n(r: TrainResult) -> float:
        return r.metrics["rmse_omega"][-1]

    out: dict = {}
    roll = [r for r in runs.values() if r.config.loss == "rolling" and r.config.n_f > 0]
    single = [r for r in runs.values() if r.config.loss == "single" and r.config.n_f > 0]
    hist = [r for r in runs.values() if r.config.loss == "rolling" and r.config.n_f > 0]
    nohist = [r for r in runs.values() if r.config.loss == "rolling" and r.config.n_f == 0]
    if roll and single:
        out["rolling_vs_single_at_N"] = {
            "rolling": at_n(roll[0]),
            "single": at_n(single[0]),
            "rolling_better": at_n(roll[0]) < at_n(single[0]),
        }
    if hist and nohist:
        out["history_vs_none_at_N"] = {
            "history": at_n(hist[0]),
            "none": at_n(nohist[0]),
            "history_better": at_n(hist[0]) < at_n(nohist[0]),
        }
    return out


def run_training(
    data_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    cfg: TrainConfig = TrainConfig(),
    ablations: bool = True,
    progress: bool = True,
    log: Callable[[str], None] = print,
    overwrite: bool = False,
) -> dict:
    """Train (and ablate), then write the checkpoint to ``out_dir``; returns the metrics block.

    An existing checkpoint in ``out_dir`` is replaced only with ``overwrite`` (checked first)."""
    out = check_output_dir(out_dir, overwrite)
    ds = load_dataset(data_path, max(cfg.n_f, 3), cfg.N)
    sha = file_sha256(data_path)
    runs: dict[str, TrainResult] = {}
    main = train_nominal(ds, cfg, log=log if not progress else None, progress=progress)
    runs["main"] = main
    if ablations:
        for name, acfg in ablation_configs(cfg).items():
            runs[name] = train_nominal(ds, acfg, log=log if not progress else None, progress=progress)
    m = main.metrics
    n = cfg.N
    metrics = {
        "test": m,
        "targets": {
            "step1_over_std": m["rmse_omega"][0] / m["omega_std"],
            "stepN_over_std": m["rmse_omega"][-1] / m["omega_std"],
            "step1_ok": m["rmse_omega"][0] <= TARGET_STEP1_OVER_STD * m["omega_std"],
            "stepN_ok": m["rmse_omega"][-1] <= TARGET_STEPN_OVER_STD * m["omega_std"],
            "N": n,
        },
        "ablations": {name: _summary(r) for name, r in runs.items() if name != "main"},
        "comparisons": comparisons(runs),
    }
    info = {
        "training": {
            "config": cfg.to_dict(),
            "history": main.history,
            "wall_s": main.wall_s,
            "ablation_configs": {k: v.to_dict() for k, v in ablation_configs(cfg).items()} if ablations else {},
        },
        "dataset": {
            "path": str(data_path),
            "sha256": sha,
            "n_trajectories": len(ds.trajectories),
            "dt_s": ds.dt_s,
            "generator": ds.generator,
            "config": ds.config,
            "split": main.split.to_dict(),
            "inputs": "state (measured) + input (commanded)",
        },
        "metrics": metrics,
    }
    save_nominal(main.model, out, info)
    log(f"wrote {out}/ (model.json, weights.npz, metrics.json)")
    for k, v in m["rmse_at"].items():
        log(f"  test rolling RMSE omega step {k:>2}: {v:.4f} rad/s  ({v / m['omega_std']:.3f} x std)")
    for name, c in metrics["comparisons"].items():
        log(f"  {name}: {json.dumps(c)}")
    return metrics
