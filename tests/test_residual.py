"""training.residual: the rolling residual loss, the prequential sigma/s_e, the weight-decay anchor.

Analytic plants only (tests/synthetic_plant.py) and random nominal models: seconds, no twin.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from synthetic_plant import SyntheticParams, SyntheticPlant, excitation

from training.features import FDELTA, FOMEGA, FV
from training.model import NominalModel
from training.residual import (
    FlatMLPAdam,
    OnlineResidual,
    ResidualConfig,
    ResidualNet,
    lambda_schedule,
    rolling_loss_grad,
    s_e_rule,
)
from training.rollout import rollout_frames_numpy, rollout_frames_torch
from twin.paper import PAPER_HORIZON
from twin.state import IOMEGA

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _model(seed: int = 0, predict_increment: bool = True) -> NominalModel:
    torch.manual_seed(seed)
    m = NominalModel(
        n_f=3,
        dt_s=0.1,
        wheelbase_m=0.5,
        predict_increment=predict_increment,
        frame_mean=[0.0, 0.0, 0.5, 0.0],
        frame_std=[0.4, 0.3, 0.3, 0.3],
        out_std=0.05,
    )
    m.eval()
    return m


def _windows(rng, batch: int, h: int):
    hist = np.stack(
        [
            rng.normal(0, 0.3, (batch, 4)),
            rng.normal(0, 0.2, (batch, 4)),
            rng.uniform(0.2, 0.8, (batch, 4)),
            rng.normal(0, 0.2, (batch, 4)),
        ],
        axis=-1,
    )
    fut = np.stack([rng.uniform(0.2, 0.8, (batch, h - 1)), rng.normal(0, 0.2, (batch, h - 1))], axis=-1)
    return hist, fut, rng.normal(0, 0.2, (batch, h))


@pytest.mark.parametrize("predict_increment", [True, False])
def test_rolling_loss_gradient_equals_torch_autograd(predict_increment):
    """Hand-written BPTT through f, e and the theta row == torch autograd of the rollout training uses."""
    model = _model(1, predict_increment)
    net = ResidualNet.for_model(model)
    rng = np.random.default_rng(0)
    w = rng.normal(0.0, 0.3, net.n_w)
    net.load_flat(w)
    hist, fut, target = _windows(rng, 24, 7)
    opt = FlatMLPAdam(net.n_in, net.hidden, w, 1e-3)
    loss = rolling_loss_grad(
        model.numpy_params(),
        model.n_f,
        model.dt_s,
        model.wheelbase_m,
        predict_increment,
        opt._wv,
        opt._gv,
        net._np_mean,
        net._np_std,
        net.out_scale,
        hist,
        fut,
        target,
    )
    _, om = rollout_frames_torch(model, torch.from_numpy(hist), torch.from_numpy(fut), residual=net, lambdas=1.0)
    lt = torch.mean((om - torch.from_numpy(target)) ** 2) / net.out_scale**2
    net.zero_grad()
    lt.backward()
    g_t = np.concatenate([p.grad.numpy().reshape(-1) for layer in net.mlp.layers for p in (layer.weight, layer.bias)])
    assert loss == pytest.approx(float(lt.detach()), rel=1e-12)
    np.testing.assert_allclose(opt.g, g_t, rtol=1e-9, atol=1e-9 * np.abs(g_t).max())
    # and the forward is the rollout the MPC / experiments use (numpy)
    _, om_np = rollout_frames_numpy(model, hist, fut, net.numpy_fn(), 1.0)
    assert np.mean((om_np - target) ** 2) / net.out_scale**2 == pytest.approx(loss, rel=1e-12)


def test_loss_horizon_one_is_the_one_step_loss():
    """h = 1: the rolling loss is exactly the teacher-forced MSE of e against omega_{k+1} - f(z_k)."""
    model = _model(2)
    net = ResidualNet.for_model(model)
    rng = np.random.default_rng(3)
    w = rng.normal(0.0, 0.3, net.n_w)
    hist, fut, target = _windows(rng, 40, 1)
    a = FlatMLPAdam(net.n_in, net.hidden, w, 1e-3)
    b = FlatMLPAdam(net.n_in, net.hidden, w, 1e-3)
    loss_r = rolling_loss_grad(
        model.numpy_params(),
        model.n_f,
        model.dt_s,
        model.wheelbase_m,
        True,
        a._wv,
        a._gv,
        net._np_mean,
        net._np_std,
        net.out_scale,
        hist,
        fut,
        target,
    )
    z = hist.reshape(hist.shape[0], -1)
    y = (target[:, 0] - model.f_omega_numpy(z)) / net.out_scale
    loss_1 = b.loss_grad((z - net._np_mean) / net._np_std, y)
    assert loss_r == pytest.approx(loss_1, rel=1e-12)
    np.testing.assert_allclose(a.g, b.g, rtol=1e-10, atol=1e-14)


def test_training_windows_are_aligned_and_inside_n_t():
    """Window i: history = measured frames, targets = the measured omega of the next h frames, z_k -> omega_{k+1}."""
    model = _model()
    cfg = ResidualConfig(n_t=50, loss_horizon=5)
    res = OnlineResidual(model, cfg)
    rng = np.random.default_rng(0)
    states = rng.normal(0.0, 0.2, (120, 5))
    inputs = rng.normal(0.0, 0.2, (120, 2))
    for x, u in zip(states, inputs, strict=False):
        res.observe(x, u)
    hist, fut, target = res.training_windows()
    assert hist.shape == (50 - 5 + 1, 4, 4) and fut.shape == (46, 4, 2) and target.shape == (46, 5)
    np.testing.assert_array_equal(target[-1], states[-5:, IOMEGA])  # the newest target is the newest omega
    np.testing.assert_array_equal(hist[-1, -1, FOMEGA], states[-6, IOMEGA])  # ...predicted from the frame before
    np.testing.assert_array_equal(fut[-1], inputs[-5:-1])  # with the inputs applied in between
    np.testing.assert_array_equal(target[0], states[-50:-45, IOMEGA])  # oldest target: n_t ticks back
    # early on the horizon shrinks to what is there, and nothing before n_f + 2 frames
    res2 = OnlineResidual(model, cfg)
    for x, u in zip(states[:4], inputs[:4], strict=False):
        res2.observe(x, u)
        assert res2.training_windows()[0].shape[0] == 0
    res2.observe(states[4], inputs[4])
    h, _, t = res2.training_windows()
    assert h.shape[0] == 1 and t.shape == (1, 1)


def _noise_run(model, cfg: ResidualConfig, ticks: int = 300, seed: int = 5):
    """The plant the nominal was fitted to, plus white omega measurement noise: nothing to learn."""
    plant = SyntheticPlant(SyntheticParams(), 0.1, seed)
    u = excitation(ticks, np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 1)
    res = OnlineResidual(model, cfg)
    s_e, ratio = [], []
    for k in range(ticks):
        x = plant.x.copy()
        x[IOMEGA] += rng.normal(0.0, 0.02)
        res.update()
        s_e.append(res.s_e)
        ratio.append(res.sigma_fe / res.sigma_f if res.sigma_f > 0 else np.nan)
        res.observe(x, u[k])
        plant.step(u[k])
    return np.array(s_e), np.array(ratio), res


def _fit_nominal_to_plant():
    from synthetic_plant import synthetic_dataset

    from training.train import TrainConfig, train_nominal

    return train_nominal(synthetic_dataset(n_traj=8, steps=300, seed=0), TrainConfig(max_epochs=4, threads=1)).model


@pytest.fixture(scope="module")
def plant_model():
    torch.set_num_threads(1)
    return _fit_nominal_to_plant()


def test_prequential_sigma_is_not_fooled_by_noise_fitting(plant_model):
    """On pure measurement noise a residual fitted on the very ticks it is judged on would claim a
    gain that is not there; the prequential sigma_fe does not, so s_e stays (mostly) off."""
    # the raw iterate (average=0), refitted hard every tick: the worst case for an in-sample judge
    cfg = ResidualConfig(steps_per_update=6, weight_decay=0.0, lr=1e-2, loss_horizon=1, average=0.0)
    se_pq, r_pq, _ = _noise_run(plant_model, cfg)
    late = slice(150, None)
    assert np.nanmedian(r_pq[late]) > 0.5  # the typical tick does not "halve" the error
    assert se_pq[late].mean() < 0.4


def test_prequential_residual_has_not_seen_the_evaluation_window(plant_model):
    """sigma_fe is the rollout of the newest residual trained before the n_e window started."""
    cfg = ResidualConfig()
    plant = SyntheticPlant(SyntheticParams(bias_omega_rad_s=0.08, gain_omega=0.7), 0.1, 3)
    u = excitation(80, np.random.default_rng(3))
    res = OnlineResidual(plant_model, cfg)
    for k in range(80):
        res.update()
        res.observe(plant.x.copy(), u[k])
        plant.step(u[k])
    fn = res._evaluation_residual()
    used = [n for n, f in res._snapshots if f is fn][0]
    assert used <= res._n_seen - cfg.n_e  # trained on frames before the window only
    assert used == max(n for n, _ in res._snapshots if n <= res._n_seen - cfg.n_e)  # the newest such
    # and recomputing sigma_fe with it reproduces the reported value; s_e follows eq. 8 exactly
    res._evaluate()
    assert res.s_e == s_e_rule(res.sigma_f, res.sigma_fe, cfg.epsilon)
    # no honest estimate before n_e ticks of data beyond the first residual: s_e = 0
    fresh = OnlineResidual(plant_model, cfg)
    for k in range(cfg.n_e + plant_model.n_f):
        fresh.observe(plant.x.copy(), u[k])
        fresh.update()
        assert fresh.s_e == 0


def test_untrained_residual_is_exactly_the_nominal_and_weight_decay_pulls_back(plant_model):
    """e = 0 at the start (zero output layer); with nothing to learn the weight decay keeps e small."""
    res = OnlineResidual(plant_model, ResidualConfig())
    z = np.random.default_rng(0).normal(size=(5, plant_model.n_in))
    np.testing.assert_array_equal(res.e_omega_numpy(z), 0.0)
    _, _, res_wd = _noise_run(plant_model, ResidualConfig(), ticks=250)
    _, _, res_0 = _noise_run(plant_model, ResidualConfig(weight_decay=0.0), ticks=250)
    w0 = res_wd._w0
    assert np.linalg.norm(res_wd.weights_flat() - w0) < np.linalg.norm(res_0.weights_flat() - w0)


def test_rolling_residual_beats_nominal_over_the_horizon_under_drift(plant_model):
    """Out-of-sample: after 150 ticks of a drift, f + e rolled 10 steps beats f (predicted before seeing)."""
    plant = SyntheticPlant(SyntheticParams(bias_omega_rad_s=0.06, gain_omega=0.75), 0.1, 11)
    n = 260
    u = excitation(n, np.random.default_rng(11))
    xs = np.empty((n + 1, 5))
    xs[0] = plant.x
    for k in range(n):
        plant.step(u[k])
        xs[k + 1] = plant.x
    res = OnlineResidual(plant_model, ResidualConfig())
    from training.features import frame_features

    err_f, err_fe = [], []
    for k in range(n):
        res.update()
        if k >= 150 and k + 10 <= n:
            hist = frame_features(xs[k - 3 : k + 1], u[k - 3 : k + 1])
            lam = np.stack([np.zeros(10), np.ones(10)])
            _, om = rollout_frames_numpy(
                plant_model, np.stack([hist, hist]), np.stack([u[k + 1 : k + 10]] * 2), res.e_omega_numpy, lam
            )
            tgt = xs[k + 1 : k + 11, IOMEGA]
            err_f.append(np.mean((om[0] - tgt) ** 2))
            err_fe.append(np.mean((om[1] - tgt) ** 2))
        res.observe(xs[k], u[k])
    assert np.mean(err_fe) < 0.5 * np.mean(err_f)


def test_config_rejects_bad_values():
    for bad in (dict(loss_horizon=0), dict(max_windows=0), dict(weight_decay=-1.0), dict(weighting="future")):
        with pytest.raises(ValueError):
            ResidualConfig(**bad)


def test_residual_bench_reports_update_times(plant_model):
    """The bench of the per-tick update (3 rolling-loss Adam steps + sigmas) runs at a full window and
    reports its statistics; whether it meets the 5 ms target is `make bench`'s residual_update_ms,
    not a test on shared cores."""
    from benchmarks.training_bench import run_residual_bench

    r = run_residual_bench(ticks=60, warmup=205)
    assert set(r) == {"median", "p99"} and 0.0 < r["median"] <= r["p99"] < float("inf")


def test_predicting_weights_are_the_ema_of_the_iterates(plant_model):
    """cfg.average: e_omega, weights_flat (the MPC's w) and the torch net all use the EMA of the Adam
    iterates started at w0; average = 0 is the raw iterate."""
    plant = SyntheticPlant(SyntheticParams(bias_omega_rad_s=0.08, gain_omega=0.7), 0.1, 4)
    u = excitation(40, np.random.default_rng(4))
    runs = {}
    for a in (0.0, 0.9):
        res = OnlineResidual(plant_model, ResidualConfig(average=a))
        ema = res.weights_flat()
        for k in range(40):
            n_before = res.n_updates
            res.update()
            if res.n_updates > n_before:
                ema = a * ema + (1.0 - a) * res._opt.w
            res.observe(plant.x.copy(), u[k])
            plant.step(u[k])
        plant = SyntheticPlant(SyntheticParams(bias_omega_rad_s=0.08, gain_omega=0.7), 0.1, 4)
        np.testing.assert_allclose(res.weights_flat(), ema, rtol=0, atol=1e-12)
        z = np.random.default_rng(1).normal(size=(4, plant_model.n_in))
        with torch.no_grad():
            e_t = res.net(torch.from_numpy(z)).numpy().ravel()
        np.testing.assert_allclose(res.e_omega_numpy(z), e_t, rtol=1e-10, atol=1e-12)
        runs[a] = res
    np.testing.assert_array_equal(runs[0.0].weights_flat(), runs[0.0]._opt.w)
    assert not np.allclose(runs[0.9].weights_flat(), runs[0.9]._opt.w)  # the average lags the iterate
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="average"):
            ResidualConfig(average=bad)


# ---------------------------------------------------------------------------- adaptive weighting
def test_adaptive_lambda_is_the_clipped_least_squares_weight():
    """lambda = argmin_l sum (d + l D)^2 = -S_dD / S_DD, clipped to [0, 1]; 0 where e contributed nothing."""
    from training.residual import adaptive_lambda

    rng = np.random.default_rng(0)
    d = rng.normal(size=(50, 4))
    big_d = -1.6 * d + 0.3 * rng.normal(size=(50, 4))  # e over-corrects: lambda ~ 1 / 1.6
    big_d[:, 1] = 0.0  # no contribution at step 1
    big_d[:, 2] = 2.0 * d[:, 2]  # e only ever hurts: lambda 0
    big_d[:, 3] = -0.3 * d[:, 3]  # e under-corrects: the unconstrained optimum lies above 1
    lam = adaptive_lambda((d * big_d).sum(0), (big_d**2).sum(0))
    grid = np.linspace(0.0, 1.0, 1001)
    best = grid[np.argmin([((d[:, 0] + g * big_d[:, 0]) ** 2).sum() for g in grid])]
    assert lam[0] == pytest.approx(best, abs=1e-3) and 0.0 < lam[0] < 1.0
    assert lam[1] == 0.0 and lam[2] == 0.0 and lam[3] == 1.0
    with pytest.raises(ValueError, match="weighting"):
        ResidualConfig(weighting="best")


def _drift_run(
    model,
    cfg: ResidualConfig,
    params: SyntheticParams,
    n: int,
    seed: int,
    noise: float = 0.0,
    score_from: int = 120,
    freeze_at: int | None = None,
):
    """Drive the analytic plant; score f, f + e, eq. 8 and the adaptive f + lambda e out of sample
    (each rolled N steps from every tick after 120 with the residual and lambdas of that tick)."""
    from training.features import frame_features

    plant = SyntheticPlant(params, 0.1, seed)
    u = excitation(n, np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 100)
    xs = np.empty((n + 1, 5))
    xs[0] = plant.x
    for k in range(n):
        plant.step(u[k])
        xs[k + 1] = plant.x
    xs[:, IOMEGA] += rng.normal(0.0, noise, n + 1)
    res = OnlineResidual(model, cfg)
    big_n = cfg.N
    err = {m: [] for m in ("f", "fe", "eq8", "adaptive")}
    for k in range(n):
        if k == freeze_at:  # the residual stops learning: a stationary combination from here on
            res.cfg = dataclasses.replace(res.cfg, steps_per_update=0)
        res.update()
        if k >= score_from and k + big_n <= n:
            hist = frame_features(xs[k - 3 : k + 1], u[k - 3 : k + 1])
            lam = np.stack(
                [np.zeros(big_n), np.ones(big_n), lambda_schedule(res.s_e, cfg.n_c, big_n), res.adaptive_lambdas(big_n)]
            )
            _, om = rollout_frames_numpy(
                model, np.stack([hist] * 4), np.stack([u[k + 1 : k + big_n]] * 4), res.e_omega_numpy, lam
            )
            tgt = xs[k + 1 : k + 1 + big_n, IOMEGA]
            for m, row in zip(err, om, strict=False):
                err[m].append((row - tgt) ** 2)
        res.observe(xs[k], u[k])
    return {m: np.sqrt(np.mean(v, axis=0)) for m, v in err.items()}, res


@pytest.mark.parametrize("case", ["drift", "noise"])
@pytest.mark.parametrize("seed", [11, 12])
def test_adaptive_is_never_much_worse_than_the_better_of_f_and_f_plus_e(plant_model, case, seed):
    """Out of sample, for a residual that has stopped learning (the rule itself): with nothing to learn
    (noise) adaptive <= 1.05 min(f, f + e) at every k; under a drift the residual pays off, lambda is
    high early, adaptive beats f at k = 1..5 and beats eq. 8 over the horizon. (Under the drift the
    1.05 bound does NOT hold at every k: measured worst ratio 1.05 and 1.33 for seeds 11 and 12 with
    the "select" rule, 1.10 and 1.43 with "least_squares", both with memory 20 at every step; see the
    docs/training.md.)"""
    cfg = ResidualConfig(horizon=PAPER_HORIZON.replace(N=20), track_adaptive=True)
    params = SyntheticParams(bias_omega_rad_s=0.06, gain_omega=0.75) if case == "drift" else SyntheticParams()
    rmse, res = _drift_run(
        plant_model, cfg, params, 480, seed, noise=0.0 if case == "drift" else 0.02, score_from=300, freeze_at=250
    )
    best = np.minimum(rmse["f"], rmse["fe"])
    ratio = rmse["adaptive"] / best
    lam = res.adaptive_lambdas()
    if case == "noise":
        assert np.all(ratio <= 1.05), ratio.round(3)
    else:
        assert np.all(rmse["fe"][:5] < rmse["f"][:5]) and lam[:5].min() > 0.5
        assert np.all(rmse["adaptive"][:5] < rmse["f"][:5])
        assert rmse["adaptive"].mean() < rmse["eq8"].mean()
    # the model-based MSEs the rule minimises: never above either endpoint (first order, in sample)
    mse_f, mse_fe, mse_w = res.adaptive_mse()
    assert np.all(mse_w <= np.minimum(mse_f, mse_fe) * (1.0 + 1e-9) + 1e-15)


def test_adaptive_scores_the_latest_windows_and_lambdas_select_the_weighting(plant_model):
    """The k-step sums come from the latest complete N-step windows (measured history, recorded
    inputs, measured targets) rolled by f and f + e; no residual (e = 0) gives lambda = 0; until
    adaptive_min_windows ticks are in, lambda is 0; lambdas() follows cfg.weighting."""
    cfg = ResidualConfig(
        horizon=PAPER_HORIZON.replace(N=12),
        weighting="adaptive",
        adaptive_min_windows=5,
        adaptive_memory_ticks=1.0,
        adaptive_memory_per_step=0.0,
        adaptive_windows=3,
        adaptive_stride=2,
        adaptive_eval="current",
    )
    plant = SyntheticPlant(SyntheticParams(bias_omega_rad_s=0.08, gain_omega=0.7), 0.1, 3)
    u = excitation(90, np.random.default_rng(3))
    res = OnlineResidual(plant_model, cfg)
    frozen = OnlineResidual(plant_model, dataclasses.replace(cfg, steps_per_update=0))
    for k in range(90):
        res.update()
        frozen.update()
        if res._ad_windows < cfg.adaptive_min_windows:
            np.testing.assert_array_equal(res.lambdas(), 0.0)
            assert not res.active
        x = plant.x.copy()
        res.observe(x, u[k])
        frozen.observe(x, u[k])
        plant.step(u[k])
    np.testing.assert_array_equal(frozen.adaptive_lambdas(), 0.0)  # e = 0 contributes nothing
    # recompute the newest tick's sums by hand (memory 1: the sums are exactly this tick's means)
    frames = np.asarray(res._frames)
    n_f, n = plant_model.n_f, cfg.N
    d_all, big_all = [], []
    for j in range(3):
        end = frames.shape[0] - 2 * j
        w = frames[end - (n_f + 1 + n) : end]
        _, om = rollout_frames_numpy(
            plant_model,
            np.stack([w[: n_f + 1]] * 2),
            np.stack([w[n_f + 1 : -1][:, [FV, FDELTA]]] * 2),
            res.e_omega_numpy,
            np.stack([np.zeros(n), np.ones(n)]),
        )
        d_all.append(om[0] - w[n_f + 1 :, FOMEGA])
        big_all.append(om[1] - om[0])
    d_all, big_all = np.array(d_all), np.array(big_all)
    res._adaptive_step()
    np.testing.assert_allclose(res._ad_dD, (d_all * big_all).mean(0), rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(res._ad_DD, (big_all**2).mean(0), rtol=1e-10, atol=1e-15)
    np.testing.assert_array_equal(res.lambdas(), res.adaptive_lambdas())
    assert res.lambdas(20).shape == (20,) and res.lambdas(20)[-1] == res.adaptive_lambdas()[-1]
    assert res.active == bool(np.any(res.adaptive_lambdas() > 0))
    eq8 = OnlineResidual(plant_model, dataclasses.replace(cfg, weighting="eq8"))
    assert eq8.lambdas(5).tolist() == [0.0] * 5  # s_e = 0 before any evidence
    with pytest.raises(ValueError, match="weighting"):
        ResidualConfig(weighting="best")


def test_adaptive_memory_grows_with_the_prediction_step(plant_model):
    """adaptive_memory_per_step: step k's sums forget with tau_k = max(memory, per_step * k); the
    recursion S_k <- (1 - 1 / tau_k) S_k + (this tick's window mean) holds per step."""
    from training.residual import adaptive_memory

    np.testing.assert_array_equal(adaptive_memory(4, 20.0), [20.0] * 4)
    np.testing.assert_array_equal(adaptive_memory(6, 2.0, 0.5), [2.0, 2.0, 2.0, 2.0, 2.5, 3.0])
    cfg = ResidualConfig(
        horizon=PAPER_HORIZON.replace(N=12),
        weighting="adaptive",
        adaptive_memory_ticks=1.5,
        adaptive_memory_per_step=0.5,
        adaptive_eval="current",
    )
    plant = SyntheticPlant(SyntheticParams(bias_omega_rad_s=0.08, gain_omega=0.7), 0.1, 5)
    u = excitation(70, np.random.default_rng(5))
    res = OnlineResidual(plant_model, cfg)
    for k in range(70):
        res.update()
        res.observe(plant.x.copy(), u[k])
        plant.step(u[k])
    frames = np.asarray(res._frames)
    n_f, n = plant_model.n_f, cfg.N
    w = frames[-(n_f + 1 + n) :]
    _, om = rollout_frames_numpy(
        plant_model,
        np.stack([w[: n_f + 1]] * 2),
        np.stack([w[n_f + 1 : -1][:, [FV, FDELTA]]] * 2),
        res.e_omega_numpy,
        np.stack([np.zeros(n), np.ones(n)]),
    )
    d, big_d = om[0] - w[n_f + 1 :, FOMEGA], om[1] - om[0]
    old_dD, old_DD = res._ad_dD.copy(), res._ad_DD.copy()
    res._adaptive_step()
    beta = 1.0 - 1.0 / np.maximum(1.5, 0.5 * np.arange(1, n + 1))
    assert beta[0] == beta[2] and beta[-1] > beta[3] > beta[2]  # longer memory far out
    np.testing.assert_allclose(res._ad_dD, beta * old_dD + d * big_d, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(res._ad_DD, beta * old_DD + big_d**2, rtol=1e-10, atol=1e-15)
    mse_f, mse_fe, mse_w = res.adaptive_mse()
    assert mse_f.shape == (n,) and np.all(mse_w <= np.minimum(mse_f, mse_fe) * (1.0 + 1e-9) + 1e-15)
    with pytest.raises(ValueError, match="adaptive_memory_per_step"):
        ResidualConfig(adaptive_memory_per_step=-1.0)
