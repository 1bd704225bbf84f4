"""The layout rules every trailer's MJCF must follow because the code relies on them
(docs/adding-a-trailer.md): the footprint box is centred on the ``centre`` site (l_hr, the judge's
trailer point and the covering circles assume it), a trailer with rigid wheels has an ``axle`` site
at their midpoint (the planner's pivot), castor wheels hang under a ``swivel_*`` body."""

from __future__ import annotations

import numpy as np
import pytest

from twin import TRAILERS, layout
from twin import names as tn
from twin.compose import compile_model
from twin.config import TwinConfig
from twin.params import params_from_model


def _model(trailer: str):
    return compile_model(TwinConfig(trailer=trailer, lidar=False))


@pytest.mark.parametrize("trailer", TRAILERS)
@pytest.mark.parametrize("rule", list(layout.RULES))
def test_every_trailer_follows_the_layout_rules(trailer, rule):
    """twin.layout holds the rules (python -m twin check-trailer reports the same): footprint box centred
    on the centre site, the rigid axle's site at the fixed wheels' midpoint, castor wheels under a
    swivel body, no castor shimmy (sigma_max < trail), a symmetric hitch stop that the trailer reaches
    before touching the vehicle."""
    m, ids = _model(trailer)
    assert layout.RULES[rule](m, ids) == []


@pytest.mark.parametrize("trailer", TRAILERS)
def test_the_pivot_is_the_rigid_axle_or_the_footprint_centre(trailer):
    m, ids = _model(trailer)
    w = ids.trailer_wheels
    rigid = [g for g, sw in zip(w.tyre_geoms, w.swivel_dofs, strict=True) if sw < 0]
    p = params_from_model(m, trailer, 0.1)
    if not rigid:  # four castors or skids: no axle, the planner pivots about the footprint centre
        assert p.l_axle_m is None and p.l_pivot_m == p.l_hr_m
        return
    xy = np.array([m.body_pos[int(m.geom_bodyid[g])][:2] for g in rigid])
    assert p.l_axle_m == pytest.approx(-xy[:, 0].mean()) and p.l_pivot_m == p.l_axle_m


def test_the_rules_see_a_broken_layout():
    """Each rule reports what a hand edit breaks (one line naming the part)."""
    m, ids = _model("luggage_cart")
    fp = m.geom(tn.TRAILER_FOOTPRINT_GEOM).id
    m.geom_pos[fp, 0] += 0.1
    assert any("not centred on site centre" in p for p in layout.footprint_problems(m, ids))
    m, ids = _model("luggage_cart")
    m.site_pos[m.site(tn.TRAILER_AXLE_SITE).id, 0] += 0.05
    assert any("midpoint" in p for p in layout.axle_problems(m, ids))
    m, ids = _model("luggage_cart")
    lat = m.joint(tn.TRAILER + "castor_fl_tyre_lateral").id
    m.jnt_stiffness[lat] = 20000.0  # sigma_max = 22.5 * 100 / 20000 = 112 mm > 45 mm trail
    assert any("shimmy" in p for p in layout.shimmy_problems(m, ids))
    m, ids = _model("luggage_cart")
    m.jnt_range[m.joint(tn.HITCH_YAW_JOINT).id] = [-1.3, 1.2]
    assert any("symmetric" in p for p in layout.hitch_stop_problems(m, ids))
    m, ids = _model("flight_case")
    m.jnt_range[m.joint(tn.HITCH_YAW_JOINT).id] = [-1.55, 1.55]
    m.geom_pos[m.geom(tn.TRAILER_FOOTPRINT_GEOM).id, 0] = -0.3  # the box 0.3 m behind the hitch: folds into the robot
    assert any("touches the vehicle" in p for p in layout.hitch_stop_problems(m, ids))


def test_axle_positions_of_the_rigid_axle_trailers():
    assert _params("platform_trolley").l_axle_m == pytest.approx(1.22)
    cart = _params("luggage_cart")
    assert cart.l_axle_m == pytest.approx(1.82) and cart.l_hr_m == pytest.approx(1.30)
    assert (cart.trailer_length_m, cart.trailer_width_m) == pytest.approx((1.2, 0.7))
    assert cart.trailer_mass_kg == pytest.approx(25.0, abs=1.0)


def _params(trailer):
    m, _ = _model(trailer)
    return params_from_model(m, trailer, 0.1)


@pytest.mark.parametrize("trailer", TRAILERS)
def test_castor_wheels_hang_under_a_swivel_body(trailer):
    m, ids = _model(trailer)
    w = ids.trailer_wheels
    for g, sw in zip(w.tyre_geoms, w.swivel_dofs, strict=True):
        b = int(m.geom_bodyid[g])
        if sw >= 0:  # castor: tyre body -> (tyre tread, twin.tyre) -> castor body with the one swivel joint -> trailer
            castor = int(m.body_parentid[b])
            if m.body(castor).name.endswith("_tread"):
                assert m.body_jntnum[castor] == 2  # lateral deflection + contact-line angle
                castor = int(m.body_parentid[castor])
            assert int(m.body_parentid[castor]) == ids.trailer_body
            j = int(m.body_jntadr[castor])
            assert m.joint(j).name.startswith(tn.TRAILER + tn.SWIVEL_JOINT_PREFIX)
            assert np.allclose(m.jnt_axis[j], [0, 0, 1])


@pytest.mark.parametrize("trailer", ["platform_trolley", "luggage_cart"])
def test_a_rigid_axle_trailer_pivots_about_its_axle_not_its_footprint_centre(trailer):
    """Physics says where the kinematic trailer's point without side slip is: the one-trailer model
    omega_zeta = (v sin theta - l_fh omega_psi cos theta) / L fits the twin with L = l_axle_m (the
    planner's pivot), and fits it several times worse with L = l_hr_m (the footprint centre)."""
    import math

    from test_twin_physics import body_velocity, quiet

    from twin import Twin
    from twin.state import IOMEGA, IPSI, IZETA

    tw = Twin(quiet(trailer=trailer, payload_kg=10.0))
    tw.reset()
    p = tw.params
    rng = np.random.default_rng(4)
    delta = 0.0
    err = {"axle": [], "centre": []}
    for k in range(300):
        if k % 20 == 0:
            delta = float(rng.uniform(-0.35, 0.35))
        o = tw.step(0.5, delta)
        x = o.state_true
        R = tw.data.xmat[tw.ids.base_body].reshape(3, 3)
        v = R[:, 0] @ body_velocity(tw, tw.ids.base_body)
        omega_psi = tw.data.cvel[tw.ids.base_body, 2]
        theta = x[IPSI] - x[IZETA]
        num = v * math.sin(theta) - p.l_fh_m * omega_psi * math.cos(theta)
        if k >= 20:
            err["axle"].append(x[IOMEGA] - num / p.l_axle_m)
            err["centre"].append(x[IOMEGA] - num / p.l_hr_m)
    rms = {k: float(np.sqrt(np.mean(np.square(e)))) for k, e in err.items()}
    assert rms["axle"] < 0.015, rms
    assert rms["centre"] > 3.0 * rms["axle"], rms
