"""Sliding feet (twin.slider): the storage box's dry friction is mu N at every heading, its feet stay loaded,
and the mechanism (frictionless condim-1 contacts + site-transmission dampers) is isotropic in the box's own
frame too, with the documented stiction."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twin import Twin, TwinConfig
from twin import names as tn
from twin.castors import contact_normal_forces_n, settle_at_rest
from twin.compose import compile_model
from twin.config import NoiseConfig
from twin.errors import TwinConfigError
from twin.slider import Slider, sliding_feet


def _tow_force_n(tw: Twin) -> np.ndarray:
    """Horizontal force (N, world) the vehicle's hitch gives the tow bar now. ``cfrc_int`` (mj_rnePostConstraint)
    counts contact forces and xfrc_applied as external but not actuator forces: it attributes the feet's
    friction actuators to the joints, so their force is taken out again."""
    m, d = tw.model, tw.data
    assert tw.slider is not None
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)
    return d.cfrc_int[tw.ids.tow_bar_body, 3:5] - tw.slider.forces_world_n(d)[:, :2].sum(0)


@pytest.mark.parametrize("heading_deg", [0.0, 22.5, 45.0])
def test_box_drag_is_mu_w_at_every_heading_with_all_feet_loaded(heading_deg: float) -> None:
    """20 kg in the box, floor friction 0.8, towed straight at 0.4 m/s along a heading measured from the floor's
    x axis (MuJoCo's pyramidal cone, world-aligned for plane contacts, gave 0.90 / 1.12 / 0.83 here)."""
    tw = Twin(
        TwinConfig(
            trailer="storage_box",
            payload_kg=20.0,
            friction=0.8,
            noise=NoiseConfig.zero(),
            lidar=False,
            start=(0.0, 0.0, math.radians(heading_deg)),
        )
    )
    tw.reset()
    slider = tw.slider
    assert slider is not None and len(slider) == 4
    feet = list(slider.feet.geoms)
    mu = float(tw.model.geom_friction[feet[0], 0])
    assert mu == pytest.approx(0.8 * 0.45)  # floor friction x skid_friction_scale (storage_box.xml)
    w_feet = sum(v for k, v in tw.static_loads_n().items() if k != "hitch")  # the weight the feet carry
    tow, loads = [], []
    for k in range(80):
        tw.step(0.4, 0.0)
        if k < 30:  # 3 s: up to speed
            continue
        u = tw.data.cvel[tw.ids.trailer_body, 3:5]
        tow.append(float(_tow_force_n(tw) @ (u / np.linalg.norm(u))))
        loads.append(contact_normal_forces_n(tw.model, tw.data, tuple(feet)))
    drag = float(np.mean(tow))
    assert drag == pytest.approx(mu * w_feet, rel=0.03), (drag, mu * w_feet)
    assert drag == pytest.approx(mu * float(np.mean(np.sum(loads, axis=1))), rel=0.03)
    assert slider.all_loaded_fraction() >= 0.95  # at every low-level tick (50 Hz)
    assert np.all(np.array(loads) > 0.0)  # and at every control step
    assert abs(math.degrees(tw.state_true()[3]) - heading_deg) < 0.5  # towed straight: no sideways drift
    assert not tw.health_report().stall


_LONE_BOX = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast" cone="pyramidal" impratio="10" solver="Newton"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" friction="0.5 0.005 0.0001"/>
    <body name="trailer/trailer" pos="0 0 0.02">
      <freejoint/>
      <inertial pos="0 0 0.05" mass="10" diaginertia="0.3 0.4 0.5"/>
      {feet}
    </body>
  </worldbody>
  <actuator>{acts}</actuator>
</mujoco>
"""


def _lone_box(condim: int = 1, mu: float = 0.4) -> mujoco.MjModel:
    feet, acts = [], []
    for name, x, y in (("fl", 0.3, 0.2), ("fr", 0.3, -0.2), ("rl", -0.3, 0.2), ("rr", -0.3, -0.2)):
        feet.append(
            f'<geom name="trailer/skid_{name}" type="sphere" size="0.02" pos="{x} {y} 0" condim="{condim}" '
            f'priority="1" friction="{mu} 0.005 0.0001"/><site name="trailer/slide_{name}" pos="{x} {y} -0.02"/>'
        )
        for axis, gear in (("x", "1 0 0 0 0 0"), ("y", "0 1 0 0 0 0")):
            acts.append(
                f'<general name="trailer/slide_{name}_{axis}" site="trailer/slide_{name}" gear="{gear}" '
                'biastype="affine" gainprm="0" forcelimited="true" forcerange="-1 1"/>'
            )
    return mujoco.MjModel.from_xml_string(_LONE_BOX.format(feet="".join(feet), acts="".join(acts)))


def _slide(m: mujoco.MjModel, v0: np.ndarray, seconds: float, push_n: np.ndarray | None = None):
    """The lone box, launched at v0 (world) with the slider refreshed every 10 physics steps (the twin's 50 Hz)."""
    d = mujoco.MjData(m)
    slider = Slider(m, sliding_feet(m))
    slider.reset()
    mujoco.mj_step(m, d, nstep=100)  # settle on the feet
    d.qvel[:2] = v0
    mujoco.mj_forward(m, d)  # already sliding at v0 (actuator_velocity of the launch state)
    if push_n is not None:
        d.xfrc_applied[1, :2] = push_n
    x0 = d.qpos[:2].copy()
    track = []
    for _ in range(round(seconds / (10 * m.opt.timestep))):
        slider.refresh(d)
        mujoco.mj_step(m, d, nstep=10)
        track.append(d.qpos[:2] - x0)
    return d, slider, np.array(track)


@pytest.mark.parametrize("angle_deg", [0.0, 22.5, 45.0, 90.0])
def test_sliding_is_isotropic_in_the_box_frame(angle_deg: float) -> None:
    """A lone box (no tow) launched at 1 m/s at an angle to its own axes stops after v^2 / (2 mu g) on a straight
    line, whatever the angle, and then stays put."""
    m = _lone_box()
    mu, g, v = 0.4, 9.81, 1.0
    a = math.radians(angle_deg)
    d, slider, track = _slide(m, np.array([v * math.cos(a), v * math.sin(a)]), 0.6)
    stop = float(np.linalg.norm(track[-1]))
    assert stop == pytest.approx(v * v / (2 * mu * g), rel=0.03)
    off_line = track @ np.array([-math.sin(a), math.cos(a)])
    assert np.abs(off_line).max() < 1e-3  # friction antiparallel to the slip: no curving
    rest = d.qpos[:2].copy()
    for _ in range(25):  # 0.5 s at rest: no creep without a load
        slider.refresh(d)
        mujoco.mj_step(m, d, nstep=10)
    assert np.linalg.norm(d.qpos[:2] - rest) < 1e-4
    assert slider.all_loaded_fraction() == 1.0


def test_stiction_creep_and_break_away_follow_the_documented_law() -> None:
    """Below mu N the friction is the stiff damper: creep at F v_lin / (mu N) (v_lin = max(v_s, mu g dt)); above it
    the box slides with acceleration (F - mu W) / m (module doc of twin.slider)."""
    m = _lone_box()
    mu, w = 0.4, 10.0 * 9.81
    d, slider, track = _slide(m, np.zeros(2), 1.0, push_n=np.array([0.5 * mu * w, 0.0]))
    creep = float(np.mean(np.diff(track[-20:, 0]))) / (10 * m.opt.timestep)
    v_lin = float(slider.linear_zone_m_s()[0])
    assert v_lin == pytest.approx(max(slider.v_s, mu * 9.81 * m.opt.timestep))
    assert creep == pytest.approx(0.5 * v_lin, rel=0.1)
    d, _, track = _slide(m, np.zeros(2), 1.0, push_n=np.array([0.0, 1.5 * mu * w]))
    acc = 2.0 * float(track[-1, 1]) / 1.0**2
    assert acc == pytest.approx(0.5 * mu * 9.81, rel=0.05)


def test_a_clamped_actuator_is_an_explicit_force() -> None:
    """What the slider relies on: implicitfast treats an unclamped damper implicitly (stable at any c) and drops
    the derivative of a clamped one, which then decelerates a 1 kg slider by exactly its force limit."""
    xml = (
        '<mujoco><option timestep="0.002" integrator="implicitfast" gravity="0 0 0"/><worldbody><body>'
        '<joint type="slide" axis="1 0 0"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/><site name="s"/>'
        '</body></worldbody><actuator><general site="s" gear="1 0 0 0 0 0" biastype="affine" biasprm="0 0 -{c}" '
        'gainprm="0" forcelimited="true" forcerange="-2 2"/></actuator></mujoco>'
    )
    for c in (100.0, 1e6):  # c dt / m = 0.2 and 2000
        m = mujoco.MjModel.from_xml_string(xml.format(c=c))
        d = mujoco.MjData(m)
        d.qvel[0] = 1.0
        mujoco.mj_step(m, d, nstep=100)
        assert d.qvel[0] == pytest.approx(1.0 - 2.0 * 0.2, abs=1e-9)  # clamped at 2 N all the way
    m = mujoco.MjModel.from_xml_string(xml.format(c=1e6).replace("-2 2", "-1e9 1e9"))
    d = mujoco.MjData(m)
    d.qvel[0] = 1.0
    mujoco.mj_step(m, d, nstep=5)
    assert 0.0 < d.qvel[0] < 1e-6  # the unclamped stiff damper: implicit, no overshoot through zero


def test_a_sliding_foot_must_be_frictionless_in_the_contact() -> None:
    with pytest.raises(TwinConfigError, match="condim 1"):
        sliding_feet(_lone_box(condim=3))
    m = _lone_box()
    m.geom_priority[:] = 0
    m.geom_condim[0] = 3  # the floor now mixes its condim 3 into the feet's contacts: friction twice
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, nstep=20)
    with pytest.raises(TwinConfigError, match="condim 3"):
        Slider(m, sliding_feet(m)).refresh(d)


def test_box_with_60_kg_at_friction_05_exceeds_the_traction_limit() -> None:
    """The HUNTER's rear tyres carry N_rear at rest; with the drawbar pull F at hitch height h the rear axle gains
    F h / wheelbase, so the most the tyres can pull is F* = mu N_rear / (1 - mu h / L). The 60 kg box's drag
    mu_skid W_feet is above it: the tow is physically impossible (the stall is reported: test_twin_loads).
    Measured: drag 0.225 x 615.6 = 138.5 N against F* = 0.5 x 213.6 / (1 - 0.5 x 0.2 / 0.549) = 130.6 N; while the
    twin tries, the mean tow force is 129.5 N (storage_box README)."""
    m, ids = compile_model(TwinConfig(trailer="storage_box", payload_kg=60.0, friction=0.5, lidar=False))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    rear = contact_normal_forces_n(m, d, tuple(int(m.geom(g).id) for g in tn.REAR_TYRE_GEOMS)).sum()
    feet = contact_normal_forces_n(m, d, ids.trailer_ground_geoms).sum()
    mu_tyre, mu_skid = 0.5, float(m.geom_friction[ids.trailer_ground_geoms[0], 0])
    tw = Twin(TwinConfig(trailer="storage_box", payload_kg=60.0, friction=0.5, lidar=False))
    p = tw.params
    h = float(tw.data.site_xpos[m.site(tn.HITCH_SITE).id, 2])
    traction = mu_tyre * rear / (1.0 - mu_tyre * h / p.wheelbase_m)
    drag = mu_skid * feet
    assert traction > mu_tyre * rear  # the pull loads the rear axle
    assert drag > traction, (drag, traction)


def test_box_rollouts_are_bit_identical_and_patches_set_the_feet_friction() -> None:
    """Same seed, same run (also after a second reset of the same twin: the slider's state is reset); a friction
    patch changes the coefficient the slider reads (the feet's geom friction)."""
    from twin.config import FrictionPatch

    cfg = TwinConfig(
        trailer="storage_box",
        terrain="bumpy",
        payload_kg=15.0,
        seed=3,
        lidar=False,
        friction_patches=(FrictionPatch(-50, 50, -50, 50, 0.5),),
    )

    def rollout(tw: Twin) -> np.ndarray:
        tw.reset()
        rng = np.random.default_rng(7)
        rows = []
        for _ in range(60):
            o = tw.step(rng.uniform(-0.5, 1.2), rng.uniform(-0.6, 0.6))
            rows.append(np.concatenate([o.state, o.state_true, tw.data.actuator_force]))
        return np.concatenate(rows)

    tw = Twin(cfg)
    a = rollout(tw)
    assert np.array_equal(a, rollout(tw))
    assert np.array_equal(a, rollout(Twin(cfg)))
    assert tw.slider is not None
    feet = list(tw.slider.feet.geoms)
    np.testing.assert_allclose(tw.model.geom_friction[feet, 0], 0.5 * 0.45)  # patch x skid_friction_scale
