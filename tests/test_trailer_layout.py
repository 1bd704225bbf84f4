"""The layout rules every trailer's MJCF must follow because the code relies on them
(docs/adding-a-trailer.md): the footprint box is centred on the ``centre`` site (l_hr, the judge's
trailer point and the covering circles assume it), a trailer with rigid wheels has an ``axle`` site
at their midpoint (the planner's pivot), castor wheels hang under a ``swivel_*`` body."""

from __future__ import annotations

import numpy as np
import pytest

from twin import TRAILERS
from twin import names as N
from twin.compose import compile_model
from twin.config import TwinConfig
from twin.params import params_from_model


def _model(trailer: str):
    return compile_model(TwinConfig(trailer=trailer, lidar=False))


@pytest.mark.parametrize("trailer", TRAILERS)
def test_footprint_box_is_centred_on_the_centre_site(trailer):
    m, ids = _model(trailer)
    fp = m.geom(N.TRAILER_FOOTPRINT_GEOM)
    assert int(fp.type[0]) == 6  # mjGEOM_BOX
    assert int(m.geom_bodyid[fp.id]) == ids.trailer_body  # in the trailer body's frame, like the site
    centre = m.site(N.TRAILER_CENTRE_SITE)
    assert int(m.site_bodyid[centre.id]) == ids.trailer_body
    np.testing.assert_allclose(fp.pos[:2], centre.pos[:2], atol=1e-9)  # x: l_hr, y: on the centre line
    assert np.allclose(fp.quat, [1, 0, 0, 0])  # axis-aligned with the tow bar
    assert centre.pos[0] < 0.0  # behind the hitch


@pytest.mark.parametrize("trailer", TRAILERS)
def test_rigid_axle_site_sits_between_the_fixed_wheels(trailer):
    m, ids = _model(trailer)
    w = ids.trailer_wheels
    rigid = [g for g, sw in zip(w.tyre_geoms, w.swivel_dofs, strict=True) if sw < 0]
    p = params_from_model(m, trailer, 0.1)
    if not rigid:  # four castors or skids: no axle, the planner pivots about the footprint centre
        assert p.l_axle_m is None and p.l_pivot_m == p.l_hr_m
        return
    assert len(rigid) == 2
    bodies = [int(m.geom_bodyid[g]) for g in rigid]
    assert all(int(m.body_parentid[b]) == ids.trailer_body for b in bodies)  # fixed to the frame
    xy = np.array([m.body_pos[b][:2] for b in bodies])
    axle = m.site(N.TRAILER_AXLE_SITE)
    np.testing.assert_allclose(axle.pos[:2], [xy[:, 0].mean(), 0.0], atol=1e-9)
    assert abs(xy[0, 1] + xy[1, 1]) < 1e-9  # symmetric about the centre line
    assert p.l_axle_m == pytest.approx(-xy[:, 0].mean()) and p.l_pivot_m == p.l_axle_m
    assert p.l_axle_m > p.l_hr_m  # the axle is behind the footprint centre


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
            assert m.joint(j).name.startswith(N.TRAILER + N.SWIVEL_JOINT_PREFIX)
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
