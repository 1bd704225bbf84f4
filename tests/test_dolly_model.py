"""The baggage dolly's model (assets/mjcf/baggage_dolly): its geometry as its README states it, static loads by
the lever rule within 0.1 N, the rated payload enforced, and check-trailer's model checks passing.

The closed-loop course of check-trailer (ci_short) runs in tests/test_closed_loop.py with every trailer.
"""

from __future__ import annotations

import pytest

from twin import TRAILERS, TwinConfig
from twin import names as tn
from twin.castors import contact_normal_forces_n, settle_at_rest
from twin.compose import compile_model
from twin.errors import TwinConfigError
from twin.params import system_params
from twin.statics import lever_rule_loads_n
from twin.trailers import rated_payload_kg

DOLLY = "baggage_dolly"
G = 9.81


def test_the_dolly_is_a_shipped_trailer_with_the_stated_geometry():
    assert DOLLY in TRAILERS
    p = system_params(DOLLY)
    assert p.l_axle_m == pytest.approx(3.0)  # hitch -> rear axle
    assert p.l_hr_m == pytest.approx(2.15)  # hitch -> deck centre
    assert (p.trailer_length_m, p.trailer_width_m) == pytest.approx((2.0, 1.2))
    assert p.hitch_limit_rad == pytest.approx(1.3)
    m, ids = compile_model(TwinConfig(trailer=DOLLY, lidar=False))
    assert float(m.body_subtreemass[ids.tow_bar_body]) == pytest.approx(60.0, abs=0.01)
    assert rated_payload_kg(DOLLY) == 200.0


@pytest.mark.parametrize(
    "payload_kg, pos",
    [(0.0, (0.0, 0.0, 0.0)), (100.0, (0.4, 0.0, 0.0)), (200.0, (0.0, 0.0, 0.1)), (200.0, (-0.5, 0.0, 0.0))],
)
def test_static_loads_follow_the_lever_rule_within_a_tenth_of_a_newton(payload_kg, pos):
    """Each wheel's settled load within 0.1 N of the lever rule (twin.statics, at the settled contact points), the
    hitch carrying half the 3 kg tow bar and nothing of the deck, and the whole weight carried."""
    m, ids = compile_model(TwinConfig(trailer=DOLLY, payload_kg=payload_kg, payload_position_m=pos, lidar=False))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    sim = contact_normal_forces_n(m, d, ids.trailer_ground_geoms)
    expected, hitch_expected = lever_rule_loads_n(m, d, ids.trailer_ground_geoms, ids.tow_bar_body, ids.trailer_body)
    assert len(sim) == 4
    assert max(abs(s - e) for s, e in zip(sim, expected, strict=True)) < 0.1, (sim, expected)
    g = float(-m.opt.gravity[2])
    hitch = float(d.cfrc_int[ids.tow_bar_body, 5])
    assert hitch == pytest.approx(0.5 * 3.0 * g, abs=0.1)
    assert hitch_expected == pytest.approx(0.5 * 3.0 * g, abs=0.1)
    weight = float(m.body_subtreemass[ids.tow_bar_body]) * g  # dolly + the payload's plates as compiled
    assert float(sim.sum()) + hitch == pytest.approx(weight, abs=0.1)


def test_the_rated_payload_is_enforced():
    assert TwinConfig(trailer=DOLLY, payload_kg=200.0, lidar=False).payload_kg == 200.0
    with pytest.raises(TwinConfigError, match="above the baggage_dolly's rated payload 200 kg"):
        TwinConfig(trailer=DOLLY, payload_kg=200.5, lidar=False)


def test_check_trailer_model_checks_pass_at_the_rating():
    """geometry, hitch stop, static loads and the short drive (towing 260 kg behind the 43.6 kg HUNTER)."""
    from twin.trailercheck import check_trailer

    results = check_trailer(DOLLY, course=False, quiet=True)
    failed = [(c.name, c.problems) for c in results if not c.ok and not c.skipped]
    assert not failed, failed
    assert [c.name for c in results if c.ok] == ["geometry", "hitch stop", "static loads", "short drive"]
