"""The twin's physics must not care which way the world points.

The same open-loop course, started at another world heading and position, must give the same trajectory in
the start's body frame; the mirrored course (steering negated) the mirrored trajectory. References: the run
itself in the rotated / mirrored world. A quarter turn and a mirror image map MuJoCo's world-fixed contact axes
onto themselves, so every cone shape must pass those; headings between them show whether a tyre's grip is
isotropic (the pyramidal cone capped |F_x| + |F_y| in world axes: the 50 kg storage box stalled when towed at
22.5 / 45 deg, 0.53 / 0.11 m against 3.59 m at 0 deg; with the elliptic cone 3.647 m at every heading).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twin import TRAILERS, Twin, TwinConfig
from twin.config import NoiseConfig

SHIFT_M = (100.0, -50.0)


def _course(n: int = 60) -> list[tuple[float, float]]:
    """1 s straight, then a left turn at 0.6 m/s, delta 0.4 rad (the trolley's hitch swings to ~60 deg)."""
    return [(0.6, 0.0 if i < 10 else 0.4) for i in range(n)]


def _body_frame_run(
    trailer: str,
    start: tuple[float, float, float],
    cmds: list[tuple[float, float]],
    payload_kg: float = 20.0,
    friction: float = 0.8,
    mirror: bool = False,
) -> tuple[np.ndarray, bool]:
    """Per control step (x, y, psi, zeta) relative to the start pose, in the start's body frame (mirrored back
    when the course was mirrored), and whether the health report saw a stall."""
    tw = Twin(
        TwinConfig(
            trailer=trailer,
            payload_kg=payload_kg,
            friction=friction,
            start=start,
            lidar=False,
            random_castors=False,
            noise=NoiseConfig.zero(),
        )
    )
    tw.reset()
    x0, y0, h0 = start
    c, s = math.cos(h0), math.sin(h0)
    sign = -1.0 if mirror else 1.0
    out = []
    for v, delta in cmds:
        st = tw.step(v, sign * delta).state_true
        dx, dy = st[0] - x0, st[1] - y0
        out.append((c * dx + s * dy, sign * (-s * dx + c * dy), sign * (st[2] - h0), sign * (st[3] - h0)))
    return np.array(out), tw.health_report().stall


def _gap(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Largest position (m) and heading (rad, vehicle or trailer) difference over the run."""
    pos = float(np.max(np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])))
    ang = float(np.max(np.abs(a[:, 2:] - b[:, 2:])))
    return pos, ang


@pytest.mark.parametrize("trailer", TRAILERS)
@pytest.mark.parametrize("heading_deg", [22.5, 45.0, 90.0])
def test_turned_and_shifted_world_gives_the_same_run(trailer: str, heading_deg: float) -> None:
    """Started at heading 22.5 / 45 / 90 deg and shifted by (100, -50) m: the body-frame run agrees within
    10 mm / 0.2 deg over 6 s with a turn (the trolley's hitch swings to ~60 deg)."""
    ref, _ = _body_frame_run(trailer, (0.0, 0.0, 0.0), _course())
    run, _ = _body_frame_run(trailer, (*SHIFT_M, math.radians(heading_deg)), _course())
    pos, ang = _gap(ref, run)
    assert pos < 0.010 and ang < math.radians(0.2), (pos, math.degrees(ang))


@pytest.mark.parametrize("trailer", TRAILERS)
def test_quarter_turn_and_shift_of_the_world_give_the_same_run(trailer: str) -> None:
    """Started at heading 90 deg and shifted by (100, -50) m: the body-frame run agrees within 1 mm / 0.01 deg
    (measured: identical to the last printed digit for every trailer)."""
    ref, _ = _body_frame_run(trailer, (0.0, 0.0, 0.0), _course())
    run, _ = _body_frame_run(trailer, (*SHIFT_M, math.pi / 2), _course())
    pos, ang = _gap(ref, run)
    assert pos < 1e-3 and ang < math.radians(0.01), (pos, math.degrees(ang))


@pytest.mark.parametrize("trailer", TRAILERS)
def test_mirrored_course_gives_the_mirrored_run(trailer: str) -> None:
    """Steering negated (left <-> right): the trajectory mirrored about the start's x axis, within 1 mm / 0.01 deg."""
    ref, _ = _body_frame_run(trailer, (0.0, 0.0, 0.0), _course())
    run, _ = _body_frame_run(trailer, (0.0, 0.0, 0.0), _course(), mirror=True)
    pos, ang = _gap(ref, run)
    assert pos < 1e-3 and ang < math.radians(0.01), (pos, math.degrees(ang))


@pytest.mark.parametrize("heading_deg", [22.5, 45.0])
def test_storage_box_tows_the_same_distance_at_any_heading(heading_deg: float) -> None:
    """50 kg storage box, friction 0.8, towed straight at 0.4 m/s for 10 s: distance within 3 % of the run at
    heading 0, no stall."""
    cmds = [(0.4, 0.0)] * 100
    ref, stall0 = _body_frame_run("storage_box", (0.0, 0.0, 0.0), cmds, payload_kg=50.0)
    run, stall = _body_frame_run("storage_box", (*SHIFT_M, math.radians(heading_deg)), cmds, payload_kg=50.0)
    d0, d = float(np.hypot(*ref[-1, :2])), float(np.hypot(*run[-1, :2]))
    assert not stall0 and not stall, (stall0, stall)
    assert abs(d - d0) < 0.03 * d0, (d0, d)


def test_hard_turn_onto_the_hitch_stop_is_the_same_at_45_deg() -> None:
    """60 kg trolley at friction 0.5, 0.8 m/s at delta 0.6 for 9 s: onto the 74.5 deg stop and dragged round on it at
    the grip limit. Headings 0 and 45 deg (shifted) end within 10 mm and 0.2 deg. Measured: identical; 214 mm /
    13 deg apart without the substeps at the hitch stop (twin.sim); pyramidal cone: 33 mm / 0.34 deg at the end,
    132 mm on the way."""
    cmds = [(0.8, 0.0 if i < 10 else 0.6) for i in range(100)]
    ref, _ = _body_frame_run("platform_trolley", (0.0, 0.0, 0.0), cmds, payload_kg=60.0, friction=0.5)
    run, _ = _body_frame_run("platform_trolley", (*SHIFT_M, math.radians(45.0)), cmds, payload_kg=60.0, friction=0.5)
    assert math.degrees(float(np.max(np.abs(ref[:, 2] - ref[:, 3])))) > 74.0  # it was on the stop
    pos, ang = _gap(ref, run)
    assert pos < 0.010 and ang < math.radians(0.2), (pos, math.degrees(ang))


def test_storage_box_at_its_traction_limit_stalls_at_every_heading() -> None:
    """60 kg box at friction 0.5: its drag exceeds the traction (storage_box README), and the health report says
    so whichever way the world points."""
    cmds = [(0.4, 0.0)] * 100
    stalls = [
        _body_frame_run("storage_box", (*SHIFT_M, math.radians(h)), cmds, payload_kg=60.0, friction=0.5)[1]
        for h in (0.0, 22.5, 45.0)
    ]
    assert stalls == [True, True, True]


@pytest.mark.slow
@pytest.mark.parametrize("trailer", TRAILERS)
def test_straight_tow_over_the_pavers_has_the_same_statistics_at_any_heading(trailer: str) -> None:
    """Bumpy pavers (axis-aligned, not rotated with the run), 20 kg, 0.8 m/s for 15 s through the arena's centre at
    headings 0 / 22.5 / 45 / 90 deg: the distance along the heading agrees within 1 %, the run stays within 0.1 m of
    its line and the drive tyres' mean slip is below 1 cm/s. Measured (trolley, flight case): 11.33-11.36 m, 4-42 mm
    aside, 0.8-2.1 mm/s."""
    from datagen.config import DatagenConfig
    from datagen.rollout import arena

    cfg = TwinConfig(
        trailer=trailer,
        payload_kg=20.0,
        terrain="bumpy",
        seed=3,
        lidar=False,
        random_castors=False,
        noise=NoiseConfig.zero(),
    )
    home, _ = arena(Twin(cfg), DatagenConfig())
    along, aside, slip = [], [], []
    for heading_deg in (0.0, 22.5, 45.0, 90.0):
        h = math.radians(heading_deg)
        x0, y0 = home[0] - 6.0 * math.cos(h), home[1] - 6.0 * math.sin(h)
        tw = Twin(dataclasses.replace(cfg, start=(x0, y0, h)))
        tw.reset()
        s = []
        for _ in range(150):
            tw.step(0.8, 0.0)
            s.append(tw.health_report().slip_speed_m_s)
        st = tw.state_true()
        dx, dy = st[0] - x0, st[1] - y0
        along.append(math.cos(h) * dx + math.sin(h) * dy)
        aside.append(abs(-math.sin(h) * dx + math.cos(h) * dy))
        slip.append(float(np.mean(s)))
    assert max(along) - min(along) < 0.01 * min(along), along
    assert max(aside) < 0.1 and max(slip) < 0.01, (aside, slip)
