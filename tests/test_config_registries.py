"""The config registries: ``load(name, **overrides)`` gives the registered default with the
overrides, accepts the enum or its value, and names the known ones for an unknown name."""

from __future__ import annotations

import pytest

from nav.mpc.config import MODES, MPCConfig, MPCMode
from nav.mpc.config import load as load_mode
from training.residual import WEIGHTINGS, ResidualConfig, Weighting
from training.residual import load as load_weighting


def test_mpc_modes() -> None:
    assert set(MODES) == set(MPCMode)
    cfg = load_mode("tracking", d_safe_m=0.2)
    assert cfg.mode is MPCMode.TRACKING and cfg.d_safe_m == 0.2
    assert load_mode(MPCMode.NAVIGATION) == MPCConfig()
    with pytest.raises(ValueError, match=r"^unknown MPC mode 'parking' \(one of navigation, tracking\)$"):
        load_mode("parking")


def test_residual_weightings() -> None:
    assert set(WEIGHTINGS) == set(Weighting)
    cfg = load_weighting("adaptive", lr=1e-3)
    assert cfg.weighting is Weighting.ADAPTIVE and cfg.lr == 1e-3
    assert load_weighting(Weighting.EQ8) == ResidualConfig()
    with pytest.raises(ValueError, match=r"^unknown residual weighting 'ramp'"):
        load_weighting("ramp")
    with pytest.raises(TypeError):  # an override that is no field of the config
        load_weighting("eq8", no_such_field=1)
