"""Trailer tyres' vertical stiffness (twin.supports) and the load split it gives off the centre line.

References: the tyre's stiffness as its MJCF states it (read from the compiled model), measured back as load
over contact depth at rest; the load split of a rigid trailer on linear springs of those stiffnesses
(``twin.statics.stiffness_rule_loads_n``, with lift-off), against the twin's settled contact forces.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin import names as tn
from twin.castors import contact_normal_forces_n, settle_at_rest
from twin.compose import compile_model, deck_half_extent_m
from twin.config import TwinConfig
from twin.statics import stiffness_rule_loads_n, support_points_xy, trailer_weight_and_cog
from twin.supports import tyre_vertical_stiffness

WHEELED = ("platform_trolley", "flight_case", "suitcase", "luggage_cart")


def _settled(trailer: str, payload_kg: float, pos: tuple[float, float, float]):
    m, ids = compile_model(TwinConfig(trailer=trailer, payload_kg=payload_kg, payload_position_m=pos, lidar=False))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    return m, ids, d


@pytest.mark.parametrize("trailer", WHEELED)
def test_every_tyre_has_the_stiffness_its_model_states(trailer: str) -> None:
    """At rest with 20 kg on the deck, load / contact depth of every tyre (castor or fixed, on whatever body) is
    the MJCF's tyre_vertical_stiffness_n_m within 1 %. Before (MuJoCo's mass-scaled contact softness): trolley
    castors 200-250 N/mm, fixed wheels 1450-4300 N/mm."""
    m, ids, d = _settled(trailer, 20.0, (0.0, 0.0, 0.0))
    kb = tyre_vertical_stiffness(m)
    assert kb is not None
    tyres = set(ids.trailer_wheels.tyre_geoms)
    seen = []
    f = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if int(c.geom1) in tyres or int(c.geom2) in tyres:
            mujoco.mj_contactForce(m, d, i, f)
            seen.append(f[0] / -c.dist)
    assert len(seen) == len(tyres)
    np.testing.assert_allclose(seen, kb[0], rtol=0.01)


@pytest.mark.parametrize("trailer", ["platform_trolley", "luggage_cart"])
def test_a_corner_load_splits_as_equal_tyre_springs_say(trailer: str) -> None:
    """60 kg at the rear-left corner of the deck: each support's load within 3 % of the weight of the rule of a
    rigid trailer on springs of the model's tyre stiffness (the diagonal castor lifts off when the rule says so).
    Before: up to 11 % of the weight away (the trolley's front-right castor kept 75 N it should not have)."""
    m0, _ = compile_model(TwinConfig(trailer=trailer, lidar=False))
    hx, hy = deck_half_extent_m(m0)
    m, ids, d = _settled(trailer, 60.0, (-0.7 * hx, 0.7 * hy, 0.0))
    supports = ids.trailer_ground_geoms
    sim = contact_normal_forces_n(m, d, supports)
    w, cog, _ = trailer_weight_and_cog(m, d, ids.tow_bar_body, ids.trailer_body)
    kb = tyre_vertical_stiffness(m)
    assert kb is not None
    rule = stiffness_rule_loads_n(support_points_xy(m, d, supports), np.full(len(supports), kb[0]), w, cog)
    why = f"{trailer}: sim {np.round(sim, 1)} N, stiffness rule {np.round(rule, 1)} N, weight {w:.1f} N"
    assert np.all(np.abs(sim - rule) <= 0.03 * w), why
