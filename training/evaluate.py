"""Rolling-prediction RMSE of omega_zeta per step 1..N (docs/architecture.md "Training evaluation")."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from datagen.io import DatasetError
from training.checkpoint import load_nominal
from training.compat import check_model_spec
from training.data import dataset_wheelbase, load_dataset, make_windows
from training.model import NominalModel
from training.rollout import rollout_frames_torch, window_inputs
from twin.state import IOMEGA


def rolling_sq_errors(model: NominalModel, windows: np.ndarray, chunk: int = 8192) -> np.ndarray:
    """Sum over windows of the squared omega error per step: ``(N,)`` (float64, no grad)."""
    n = windows.shape[1] - model.n_f - 1
    acc = np.zeros(n)
    dtype = model.z_mean.dtype
    with torch.no_grad():
        for i in range(0, windows.shape[0], chunk):
            b = torch.from_numpy(np.ascontiguousarray(windows[i : i + chunk])).to(dtype)
            hist, future_u, target = window_inputs(b, model.n_f)
            _, omega = rollout_frames_torch(model, hist, future_u)
            acc += ((omega - target) ** 2).sum(dim=0).to(torch.float64).numpy()
    return acc


def rolling_rmse(model: NominalModel, windows: np.ndarray, chunk: int = 8192) -> np.ndarray:
    """RMSE of omega_zeta at rolling steps 1..N over ``windows (W, n_f + 1 + N, 4)``."""
    if windows.shape[0] == 0:
        raise ValueError("no windows to evaluate")
    return np.sqrt(rolling_sq_errors(model, windows, chunk) / windows.shape[0])


def evaluate_checkpoint(model_dir: str | os.PathLike, data_path: str | os.PathLike, horizon: int | None = None) -> dict:
    """``training eval``: the model's rolling RMSE over every window of every trajectory."""
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= 1000):
        raise ValueError(f"horizon must be an integer in [1, 1000] steps, got {horizon!r}")
    model = load_nominal(model_dir)
    n = int(horizon or model.horizon)
    ds = load_dataset(data_path, model.n_f, n)
    # the data must come from the robot the model was made for (training.compat)
    check_model_spec(
        model.spec(),
        dt_s=ds.dt_s,
        wheelbase_m=dataset_wheelbase(ds, str(data_path)),
        where=str(model_dir),
        against=f"the dataset {data_path}",
    )
    total = np.zeros(n)
    count = 0
    for tr in ds.trajectories:  # per trajectory keeps memory flat for big datasets
        w = make_windows([tr], model.n_f, n, 1)
        if w.shape[0]:
            total += rolling_sq_errors(model, w)
            count += w.shape[0]
    if count == 0:
        raise DatasetError(f"{data_path}: no trajectory is long enough for a window of n_f + 1 + {n} steps")
    rmse = np.sqrt(total / count)
    if not np.all(np.isfinite(rmse)):
        raise ValueError(f"rolling RMSE is not finite for {data_path} (the model diverges on this data)")
    omega = np.concatenate([tr.state[:, IOMEGA] for tr in ds.trajectories])
    return {
        "model": str(Path(model_dir)),
        "data": str(Path(data_path)),
        "windows": int(count),
        "rmse_omega": [float(v) for v in rmse],
        "omega_std": float(np.std(omega)),
    }
