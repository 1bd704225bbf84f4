"""One source per paper parameter: ``nav.config.resolve_config`` derives the values two components share
(N and n_c for the MPC and the residual, n_f and dt_s from the model checkpoint), refuses overrides
that disagree, and ``config.json`` is exactly the config the stack was built with."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from nav.config import RunConfig, check_stack_config, model_binding, resolve_config, section_dict
from nav.scenario import ScenarioError, load_scenario
from training.checkpoint import load_nominal
from training.residual import OnlineResidual, lambda_schedule
from twin import paper
from twin.params import system_params

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "nominal"
DEMO = REPO / "scenarios" / "demo.toml"


def _scenario(**nav):
    return dataclasses.replace(load_scenario(DEMO), nav=nav)


def _params(sc):
    return system_params(sc.trailer, sc.payload_kg)


def test_defaults_come_from_the_paper_module_and_the_model():
    sc = _scenario()
    cfg = resolve_config(sc, MODEL, params=_params(sc))
    n_f, dt_s = model_binding(MODEL)
    assert (cfg.mpc.n_f, cfg.mpc.dt_s) == (n_f, dt_s)
    assert cfg.mpc.horizon is cfg.residual_cfg.horizon
    assert (cfg.mpc.N, cfg.mpc.n_c) == (paper.PAPER_HORIZON.N, paper.PAPER_HORIZON.n_c)
    r = cfg.residual_cfg
    assert (r.n_t, r.n_e, r.epsilon) == (paper.N_T, paper.N_E, paper.EPSILON)


@pytest.mark.parametrize("section, key", [("mpc", "n_c"), ("residual", "n_c")])
def test_n_c_override_reaches_the_mpc_and_the_residual(section, key):
    sc = _scenario(**{section: {key: 7}})
    cfg = resolve_config(sc, MODEL, params=_params(sc))
    assert cfg.mpc.n_c == cfg.residual_cfg.n_c == 7
    # the MPC's eq. 8 weights and the residual's (its sigma_w uses lambda_schedule at cfg.n_c)
    res = OnlineResidual(load_nominal(MODEL), cfg.residual_cfg)
    res.s_e = 1
    np.testing.assert_allclose(cfg.mpc.lambda_e(1.0), res.lambdas())
    np.testing.assert_allclose(res.lambdas(), lambda_schedule(1, 7, cfg.mpc.N))
    assert res.lambdas()[7] == 0.0 and res.lambdas()[6] > 0.0


def test_horizon_override_reaches_the_residual():
    sc = _scenario(mpc={"N": 20})
    cfg = resolve_config(sc, MODEL, params=_params(sc))
    assert cfg.mpc.N == cfg.residual_cfg.horizon.N == 20


def test_disagreeing_n_c_overrides_are_refused():
    sc = _scenario(mpc={"n_c": 10}, residual={"n_c": 12})
    with pytest.raises(ScenarioError) as ei:
        resolve_config(sc, MODEL, params=_params(sc))
    msg = str(ei.value)
    assert "\n" not in msg and "nav.mpc.n_c" in msg and "nav.residual.n_c" in msg


@pytest.mark.parametrize("key, value", [("n_f", 2), ("dt_s", 0.05)])
def test_n_f_or_dt_override_that_mismatches_the_model_is_refused(key, value):
    sc = _scenario(mpc={key: value})
    with pytest.raises(ScenarioError) as ei:
        resolve_config(sc, MODEL, params=_params(sc))
    msg = str(ei.value)
    assert "\n" not in msg and f"nav.mpc.{key}" in msg and "model" in msg


def test_matching_n_f_override_is_accepted():
    n_f, dt_s = model_binding(MODEL)
    sc = _scenario(mpc={"n_f": n_f, "dt_s": dt_s})
    cfg = resolve_config(sc, MODEL, params=_params(sc))
    assert cfg.mpc.n_f == n_f


def test_robot_control_period_must_match_the_model():
    sc = _scenario()
    params = dataclasses.replace(_params(sc), control_dt_s=0.05)
    with pytest.raises(ScenarioError, match="control period"):
        resolve_config(sc, MODEL, params=params)


def test_residual_off_is_recorded_as_no_training():
    sc = _scenario()
    assert resolve_config(sc, MODEL, residual=False, params=_params(sc)).residual_cfg.steps_per_update == 0


def test_a_hand_made_config_that_disagrees_is_refused_not_patched():
    sc = _scenario()
    cfg = resolve_config(sc, MODEL, params=_params(sc))
    bad = dataclasses.replace(
        cfg, mpc=dataclasses.replace(cfg.mpc, horizon=cfg.mpc.horizon.replace(n_f=cfg.mpc.n_f + 1, n_c=5))
    )
    with pytest.raises(ValueError) as ei:
        check_stack_config(bad, cfg.mpc.n_f, cfg.mpc.dt_s)
    assert "mpc.n_f" in str(ei.value) and "mpc.n_c" in str(ei.value)
    check_stack_config(cfg, cfg.mpc.n_f, cfg.mpc.dt_s)  # the resolved one passes


@pytest.mark.slow
def test_config_json_is_the_config_the_stack_ran(tmp_path, monkeypatch):
    """A real run (twin + NavStack, 1.5 s): the stack's components hold exactly config.json's values."""
    import nav.loop.stack as stack_mod
    from nav.loop import run_scenario, runner

    built = []

    class Spy(stack_mod.NavStack):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            built.append(self)

    monkeypatch.setattr(runner, "NavStack", Spy)  # the stack the runner builds
    sc = dataclasses.replace(
        load_scenario(REPO / "scenarios" / "ci_short.toml"),
        time_limit_s=1.5,
        nav={"mpc": {"n_c": 12}, "residual": {"n_e": 10}},
    )
    run_scenario(sc, tmp_path, MODEL, residual=True)
    (stack,) = built
    on_disk = json.loads((tmp_path / "config.json").read_text())
    assert isinstance(stack.cfg, RunConfig) and on_disk == json.loads(stack.cfg.to_json())
    assert on_disk["mpc"] == json.loads(json.dumps(section_dict("mpc", stack.mpc.cfg)))
    assert on_disk["residual_cfg"] == json.loads(json.dumps(section_dict("residual", stack.residual.cfg)))
    assert stack.mpc.cfg is stack.cfg.mpc and stack.residual.cfg is stack.cfg.residual_cfg
    assert on_disk["mpc"]["n_c"] == on_disk["residual_cfg"]["n_c"] == 12
    assert on_disk["mpc"]["n_f"] == stack.model.n_f and on_disk["mpc"]["dt_s"] == stack.model.dt_s
    assert stack.perception.n_slots == on_disk["mpc"]["M"]
