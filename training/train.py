"""Offline training of the nominal model (paper Alg. 1, Sec. VI-B).

Rolling loss (default): every batch is rolled out N steps with the model's own theta/omega fed
back (Alg. 1), loss = sum over steps of the MSE of omega_zeta. Single-step loss (ablation): the
same windows, but every step is teacher-forced from measured frames. Adam with the learning rate
decaying exponentially from 1e-2 to 1e-5 over ``max_epochs``, batch 256, gradient-norm clipping,
early stopping on the validation loss (rolling for the rolling model) with the best epoch kept.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from datagen.io import Dataset
from training.data import Split, dataset_split, dataset_wheelbase, frame_stats, make_windows, trajectory_strata
from training.evaluate import rolling_rmse
from training.features import FOMEGA
from training.model import NOMINAL_HIDDEN, NominalModel
from training.rollout import rollout_frames_torch, window_inputs
from ttutil.fields import param
from twin.paper import PAPER_HORIZON, Horizon, HorizonView
from twin.state import IOMEGA

LOSSES = ("rolling", "single")
REPORT_STEPS = (1, 10, 20, 30)


@dataclass(frozen=True)
class TrainConfig(HorizonView):
    """Nominal-model training settings; defaults reproduce the paper (Sec. VI-B) where it is specific."""

    # N and n_f are used; the model's dt_s is the dataset's and n_c is the residual's
    horizon: Horizon = param(PAPER_HORIZON, "N rolling steps and n_f history frames (Sec. VI-A/B)")
    hidden: tuple[int, ...] = param(NOMINAL_HIDDEN, "hidden layer sizes of f_omega (paper: 64-32-16, tanh)")
    loss: str = param("rolling", "rolling (Alg. 1) or single (teacher-forced one-step ablation)")
    predict_increment: bool = param(True, "MLP output = omega_{k+1} - omega_k (see training.model)")
    batch_size: int = param(256, "windows per Adam step (paper)", lo=1)
    lr_start: float = param(1e-2, "learning rate at the start (decays exponentially)", lo=0.0)
    lr_end: float = param(1e-5, "learning rate after max_epochs", lo=0.0)
    max_epochs: int = param(30, "epochs at most", lo=1)
    patience: int = param(6, "early stopping: epochs without a better validation loss", lo=1)
    min_epochs: int = param(3, "epochs before early stopping may end the run", lo=1)
    # rolling BPTT through 30 steps can spike
    grad_clip: float = param(1.0, "max gradient norm (0 = no clipping)", lo=0.0)
    split: tuple[float, float, float] = param(
        (0.8, 0.1, 0.1), "train / validation / test fractions of the trajectories"
    )
    strata: tuple[str, ...] = param(("trailer", "terrain"), "trajectory attributes the split is stratified by")
    seed: int = param(0, "split, initial weights and batch order")
    window_stride: int = param(1, "training windows start every stride ticks (val/test: every tick)", lo=1)
    # 1 is fastest for these tiny matmuls on the shared 2-core box (3.3 s vs 32 s per epoch)
    threads: int = param(1, "torch threads while training", lo=1)
    train_dtype: Literal["float32", "float64"] = param("float32", "training precision; the saved model is float64")
    time_budget_s: float | None = param(None, "stop after the epoch that crosses this wall time", unit="s", lo=0.0)

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if not isinstance(self.horizon, Horizon):
            raise ValueError(f"horizon must be a twin.paper.Horizon, got {self.horizon!r}")
        if self.batch_size < 1 or self.max_epochs < 1:
            raise ValueError("batch_size >= 1, max_epochs >= 1 required")
        if self.train_dtype not in ("float32", "float64"):
            raise ValueError("train_dtype must be float32 or float64")

    def to_dict(self) -> dict:
        """The flat record ``model.json`` keeps (``n_f`` and ``horizon`` = N first, as it always was)."""
        d = dataclasses.asdict(self)
        d.pop("horizon")
        return {"n_f": self.n_f, "horizon": self.N, **d}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`: ``n_f`` and ``horizon`` (N) go into the horizon record."""
        d = dict(d)
        hz = PAPER_HORIZON.replace(**{k: int(d.pop(src)) for src, k in (("n_f", "n_f"), ("horizon", "N")) if src in d})
        tuples = {"hidden", "split", "strata"}
        kw: dict[str, Any] = {k: tuple(v) if k in tuples else v for k, v in d.items()}
        return cls(horizon=hz, **kw)


@dataclass
class TrainResult:
    model: NominalModel  # float64, eval mode
    config: TrainConfig
    split: Split
    history: list[dict] = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    wall_s: float = 0.0


def _loss(model: NominalModel, batch: torch.Tensor, mode: str, inv_var: float) -> torch.Tensor:
    """Sum over the N steps of the per-step MSE of omega_zeta (Alg. 1), scaled by 1/var(omega)."""
    n_f = model.n_f
    hist, future_u, target = window_inputs(batch, n_f)
    if mode == "rolling":
        _, omega = rollout_frames_torch(model, hist, future_u)
    else:  # teacher forcing: z_k from measured frames at every step
        n = target.shape[1]
        z = batch.unfold(1, n_f + 1, 1)[:, :n]  # (B, N, 4, n_f + 1)
        z = z.permute(0, 1, 3, 2).reshape(batch.shape[0], n, -1)
        omega = model.f_omega(z)
    return ((omega - target) ** 2).mean(dim=0).sum() * inv_var


def _eval_loss(model: NominalModel, windows: torch.Tensor, mode: str, inv_var: float, chunk: int = 8192) -> float:
    total = 0.0
    with torch.no_grad():
        for i in range(0, windows.shape[0], chunk):
            b = windows[i : i + chunk]
            total += float(_loss(model, b, mode, inv_var)) * b.shape[0]
    return total / max(windows.shape[0], 1)


def build_model(cfg: TrainConfig, dt_s: float, wheelbase_m: float, stats, dtype: torch.dtype) -> NominalModel:
    fm, fs, om, os_ = stats
    return NominalModel(
        n_f=cfg.n_f,
        dt_s=dt_s,
        wheelbase_m=wheelbase_m,
        hidden=cfg.hidden,
        predict_increment=cfg.predict_increment,
        frame_mean=fm,
        frame_std=fs,
        out_mean=om,
        out_std=os_,
        horizon=cfg.N,
        dtype=dtype,
    )


def rmse_summary(rmse: np.ndarray, omega_std: float) -> dict:
    """RMSE at the report steps (1, 10, 20, 30 where available) and relative to std(omega)."""
    steps = [s for s in REPORT_STEPS if s <= len(rmse)]
    return {
        "rmse_omega": [float(r) for r in rmse],
        "rmse_at": {str(s): float(rmse[s - 1]) for s in steps},
        "rmse_over_std_at": {str(s): float(rmse[s - 1] / omega_std) for s in steps},
    }


def train_nominal(
    ds: Dataset, cfg: TrainConfig = TrainConfig(), log: Callable[[str], None] | None = None, progress: bool = False
) -> TrainResult:
    """Train f_omega on ``ds`` (split by trajectory); returns the best-validation model + metrics."""
    t_start = time.perf_counter()
    old_threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(cfg.threads)))
    try:
        return _train(ds, cfg, log or (lambda s: None), progress, t_start)
    finally:
        torch.set_num_threads(old_threads)


@dataclass
class _Windows:
    """The split and its windows, as the epochs and the test metrics use them."""

    split: Split
    sets: dict[str, list]
    wheelbase_m: float
    stats: tuple
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray
    inv_var: float


def _windows(ds: Dataset, cfg: TrainConfig, log) -> _Windows:
    split = dataset_split(ds, cfg.split, cfg.seed, cfg.strata)
    by_id = {tr.id: tr for tr in ds.trajectories}
    sets = {name: [by_id[i] for i in getattr(split, name)] for name in ("train", "val", "test")}
    stats = frame_stats(sets["train"], cfg.predict_increment)
    w_train = make_windows(sets["train"], cfg.n_f, cfg.N, cfg.window_stride)
    w_val = make_windows(sets["val"], cfg.n_f, cfg.N, 1)
    w_test = make_windows(sets["test"], cfg.n_f, cfg.N, 1)
    for name, w in (("train", w_train), ("val", w_val), ("test", w_test)):
        if w.shape[0] == 0:
            raise ValueError(f"the {name} split has no window of {cfg.n_f + 1 + cfg.N} steps")
    omega_var = float(np.var(w_train[:, cfg.n_f + 1 :, FOMEGA]))
    log(
        f"windows: train {w_train.shape[0]}, val {w_val.shape[0]}, test {w_test.shape[0]} "
        f"(trajectories {len(split.train)}/{len(split.val)}/{len(split.test)}); loss={cfg.loss}, n_f={cfg.n_f}"
    )
    return _Windows(split, sets, dataset_wheelbase(ds), stats, w_train, w_val, w_test, 1.0 / max(omega_var, 1e-12))


def _fit(
    model: NominalModel, win: _Windows, cfg: TrainConfig, dtype: torch.dtype, log, progress: bool, t_start: float
) -> tuple[tuple[float, int, dict], list[dict]]:
    """Adam epochs with early stopping; returns ``((best val loss, its epoch, its state), history)``."""
    tw = torch.from_numpy(win.train).to(dtype)
    tv = torch.from_numpy(win.val).to(dtype)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr_start)
    n_batches = math.ceil(tw.shape[0] / cfg.batch_size)
    total_iters = cfg.max_epochs * n_batches
    gamma = (cfg.lr_end / cfg.lr_start) ** (1.0 / max(total_iters - 1, 1))  # 1e-2 -> 1e-5
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma)
    rng = np.random.default_rng(cfg.seed)
    best = (math.inf, -1, copy.deepcopy(model.state_dict()))
    history: list[dict] = []
    epochs: Iterable[int] = range(cfg.max_epochs)
    bar: Any = None  # the tqdm progress bar when progress is on
    if progress:
        from tqdm import tqdm

        epochs = bar = tqdm(epochs, desc=f"train ({cfg.loss}, n_f={cfg.n_f})", unit="epoch")
    for epoch in epochs:
        t_ep = time.perf_counter()
        model.train()
        perm = torch.from_numpy(rng.permutation(tw.shape[0]))
        run = 0.0
        for b in range(n_batches):
            batch = tw[perm[b * cfg.batch_size : (b + 1) * cfg.batch_size]]
            opt.zero_grad(set_to_none=True)
            loss = _loss(model, batch, cfg.loss, win.inv_var)
            loss.backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            sched.step()
            run += float(loss.detach())
        model.eval()
        val = _eval_loss(model, tv, cfg.loss, win.inv_var)
        rec = {
            "epoch": epoch,
            "train_loss": run / n_batches,
            "val_loss": val,
            "lr": opt.param_groups[0]["lr"],
            "epoch_s": time.perf_counter() - t_ep,
        }
        history.append(rec)
        if bar is not None:
            bar.set_postfix(train=f"{rec['train_loss']:.3g}", val=f"{val:.3g}")
        log(
            f"epoch {epoch:3d}  train {rec['train_loss']:.4g}  val {val:.4g}  lr {rec['lr']:.2e}  {rec['epoch_s']:.1f}s"
        )
        if val < best[0]:
            best = (val, epoch, copy.deepcopy(model.state_dict()))
        elif epoch - best[1] >= cfg.patience and epoch + 1 >= cfg.min_epochs:
            log(f"early stop at epoch {epoch} (best {best[1]})")
            break
        if cfg.time_budget_s is not None and time.perf_counter() - t_start > cfg.time_budget_s:
            log(f"time budget {cfg.time_budget_s}s reached at epoch {epoch}")
            break
    return best, history


def _test_metrics(final: NominalModel, ds: Dataset, win: _Windows, cfg: TrainConfig) -> dict:
    """Rolling RMSE on the test split, overall and per stratum."""
    rmse = rolling_rmse(final, win.test)
    test = win.sets["test"]
    omega_std_test = float(np.std(np.concatenate([t.state[:, IOMEGA] for t in test])))
    by_condition = {}
    strata = trajectory_strata(ds, cfg.strata)
    for key in sorted({strata[t.id] for t in test}, key=str):
        trs = [t for t in test if strata[t.id] == key]
        w = make_windows(trs, cfg.n_f, cfg.N, 1)
        if w.shape[0]:
            std_c = float(np.std(np.concatenate([t.state[:, IOMEGA] for t in trs])))
            r = rolling_rmse(final, w)
            by_condition["/".join(str(k) for k in key)] = {
                "trajectories": len(trs),
                "windows": int(w.shape[0]),
                "omega_std": std_c,
                "rmse_at": rmse_summary(r, std_c)["rmse_at"],
            }
    return {
        "split": "test",
        "windows": int(win.test.shape[0]),
        "omega_std": omega_std_test,
        **rmse_summary(rmse, omega_std_test),
        "by_condition": by_condition,
    }


def _train(ds: Dataset, cfg: TrainConfig, log, progress: bool, t_start: float) -> TrainResult:
    win = _windows(ds, cfg, log)
    dtype = torch.float32 if cfg.train_dtype == "float32" else torch.float64
    torch.manual_seed(cfg.seed)
    model = build_model(cfg, ds.dt_s, win.wheelbase_m, win.stats, dtype)
    best, history = _fit(model, win, cfg, dtype, log, progress, t_start)
    model.load_state_dict(best[2])
    final = build_model(cfg, ds.dt_s, win.wheelbase_m, win.stats, torch.float64)
    final.load_state_dict({k: v.to(torch.float64) for k, v in model.state_dict().items()})
    final.eval()
    final.requires_grad_(False)
    metrics = _test_metrics(final, ds, win, cfg)
    wall = time.perf_counter() - t_start
    metrics |= {
        "best_epoch": best[1],
        "epochs_run": len(history),
        "best_val_loss": best[0],
        "train_wall_s": wall,
    }
    log(
        "test rolling RMSE omega: "
        + ", ".join(f"step {k}: {v:.4f}" for k, v in metrics["rmse_at"].items())
        + f" (std {metrics['omega_std']:.4f}); {wall:.1f}s"
    )
    return TrainResult(final, cfg, win.split, history, metrics, wall)
