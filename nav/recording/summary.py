"""``summary.png``: a picture of one run for a user without Rerun (matplotlib, Agg, headless).

The run's bag is read back through :func:`nav.recording.replay.replay_mcap` into a
:class:`SummaryCollector` (a Recorder that only keeps arrays), then drawn: the map with the true
static obstacles, the walkers' paths, start and goal, every plan of the vehicle's rear axle and the
trailer towed along it, and the driven paths of vehicle and trailer (ground truth where the bag has
it); below, hitch angle (with the mechanical limit), speed and steering (measured and commanded)
over time. ``nav run`` writes it beside ``run.mcap`` (``nav.loop.runner``, ``summary=True``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from nav.io.types import Command, GroundTruth, Observation, PlanInfo
from nav.recording.replay import replay_mcap, run_info_from_bag
from nav.recording.scene import obstacle_outlines
from ros2wire.mcap_read import bag_metadata
from ttutil.atomic import temp_path_beside
from ttutil.outpath import replace_into_place
from twin import geometry as G
from twin.params import SystemParams
from twin.state import IDELTA, IV, IX, IY, IZETA

SUMMARY_NAME = "summary.png"


class SummaryCollector:
    """A :class:`nav.io.types.Recorder` keeping what the summary draws."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.state: list[np.ndarray] = []
        self.meas: list[np.ndarray] = []
        self.hitch: list[float] = []
        self.truth: list[np.ndarray] = []
        self.cmd: list[tuple[float, float, float]] = []
        self.plans: list[tuple[float, np.ndarray]] = []  # (t, (K, 3) rear-axle poses) at each new plan
        self.walkers: list[np.ndarray] = []  # (K, 3) true [x, y, r] per tick

    def observation(self, obs: Observation) -> None:
        self.t.append(float(obs.t_s))
        self.state.append(np.asarray(obs.state, dtype=float))
        self.meas.append(np.asarray(obs.input_meas, dtype=float))
        self.hitch.append(float(obs.hitch_angle_rad))

    def command(self, cmd: Command) -> None:
        self.cmd.append((float(cmd.t_s), float(cmd.v_m_s), float(cmd.delta_rad)))

    def plan(self, info: PlanInfo) -> None:
        ref = np.asarray(info.ref_path, dtype=float)
        if ref.size == 0:
            return
        ref = ref.reshape(len(ref), -1)
        if not self.plans or self.plans[-1][1].shape != ref.shape or not np.array_equal(self.plans[-1][1], ref):
            self.plans.append((float(info.t_s), ref))

    def ground_truth(self, gt: GroundTruth) -> None:
        self.truth.append(np.asarray(gt.state_true, dtype=float))
        mv = np.asarray(gt.moving_obstacles, dtype=float).reshape(-1, 3)
        self.walkers.append(mv)

    def close(self) -> None:
        pass


def towed_trailer_path(poses: np.ndarray, zeta0_rad: float, params: SystemParams) -> np.ndarray:
    """(K, 2) trailer reference points towed along the rear-axle poses by a bar of ``l_hr`` from the
    hitch (a discrete tractrix: each step the point moves straight towards the hitch). ``poses``:
    (K, 3) x, y, yaw, or (K, 2) x, y with the yaw taken from the path's direction (forward driving)."""
    poses = np.asarray(poses, dtype=float)
    if poses.shape[1] == 2:
        d = np.gradient(poses, axis=0) if len(poses) > 1 else np.zeros_like(poses)
        poses = np.column_stack([poses, np.arctan2(d[:, 1], d[:, 0])])
    hitch = poses[:, :2] - params.l_fh_m * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1)
    r = hitch[0] - params.l_hr_m * np.array([math.cos(zeta0_rad), math.sin(zeta0_rad)])
    out = [r]
    for h in hitch[1:]:
        d = h - r
        n = float(np.hypot(*d))
        if n > 1e-9:
            r = h - params.l_hr_m * d / n
        out.append(r)
    return np.asarray(out)


def _state_at(col: SummaryCollector, t_s: float) -> np.ndarray | None:
    if not col.t:
        return None
    i = int(np.clip(np.searchsorted(np.asarray(col.t), t_s), 0, len(col.t) - 1))
    return col.state[i]


def draw_summary(
    col: SummaryCollector, params: SystemParams, run_info: dict[str, Any], result: dict[str, Any], path: Path
) -> Path:
    """Draw the collected run into ``path`` (PNG, written to a temp file and renamed)."""
    fig = summary_figure(col, params, run_info, result)
    path = Path(path)
    tmp = temp_path_beside(path)
    try:
        with open(tmp, "wb") as fh:
            fig.savefig(fh, format="png")
        replace_into_place(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def summary_figure(col: SummaryCollector, params: SystemParams, run_info: dict[str, Any], result: dict[str, Any]):
    """The figure (matplotlib ``Figure`` on an Agg canvas: no display, no pyplot state): the map
    above (world, plans, driven paths and snapshots), hitch, speed and steering over time below."""
    if not col.t:
        raise ValueError("no robot state recorded: nothing to draw")
    fig = Figure(figsize=(12.0, 9.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 3, height_ratios=(2.2, 1.0))
    ax = fig.add_subplot(grid[0, :])
    ax.set_title(_title(col, params, run_info, result))
    _draw_world(ax, dict(run_info.get("scene") or {}))
    _draw_plans(ax, col, params)
    _draw_driven(ax, col, params)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9)
    _draw_over_time([fig.add_subplot(grid[1, i]) for i in range(3)], col, params)
    return fig


def _title(col: SummaryCollector, params: SystemParams, run_info: dict[str, Any], result: dict[str, Any]) -> str:
    ok = "SUCCESS" if result.get("success") else f"FAILED ({result.get('failure_reason') or 'unknown'})"
    return (
        f"{result.get('scenario', run_info.get('scenario', ''))}: {ok} - {params.trailer} "
        f"({float(result.get('payload_kg', run_info.get('payload_kg', 0.0))):g} kg), "
        f"time {float(result.get('time_s', col.t[-1])):.1f} s, "
        f"goal error {float(result.get('goal_error_m', math.nan)):.2f} m"
    )


def _draw_world(ax, scene: dict[str, Any]) -> None:
    """The true static obstacles, the walkers' routes, start and goal (with its tolerance)."""
    for k, outline in enumerate(obstacle_outlines(scene)):
        ax.add_patch(Polygon(outline, closed=True, fc="0.55", ec="0.25", lw=0.8, label="obstacle" if k == 0 else None))
    for k, d in enumerate(scene.get("dynamic", ())):
        w = np.asarray(d["waypoints"], dtype=float).reshape(-1, 2)
        ax.plot(w[:, 0], w[:, 1], ls=":", color="plum", lw=1.0, label="walker route" if k == 0 else None)
    if "start" in scene:
        ax.plot(scene["start"]["x"], scene["start"]["y"], marker="o", ms=8, color="k", ls="none", label="start")
    if "goal" in scene:
        g = scene["goal"]
        ax.add_patch(Circle((g["x"], g["y"]), g.get("tolerance_m", 0.5), fc="none", ec="tab:green", lw=1.5, ls="--"))
        ax.plot(g["x"], g["y"], marker="*", ms=14, color="tab:green", ls="none", label="goal (trailer)")


def _draw_plans(ax, col: SummaryCollector, params: SystemParams) -> None:
    """Every new plan of the rear axle (the last one bold), and the trailer towed along it."""
    for k, (t_plan, ref) in enumerate(col.plans):
        last = k == len(col.plans) - 1
        ax.plot(
            ref[:, 0],
            ref[:, 1],
            color="tab:green",
            lw=1.6 if last else 0.8,
            alpha=0.9 if last else 0.35,
            label=f"planned, vehicle ({len(col.plans)} plan{'s' if len(col.plans) != 1 else ''})" if last else None,
        )
        s0 = _state_at(col, t_plan)
        if s0 is not None and len(ref) > 1:
            tp = towed_trailer_path(ref[:, :3], float(s0[IZETA]), params)
            ax.plot(
                tp[:, 0],
                tp[:, 1],
                color="yellowgreen",
                ls="--",
                lw=1.2 if last else 0.6,
                alpha=0.9 if last else 0.3,
                label="planned, trailer (towed along the plan)" if last else None,
            )


def _draw_driven(ax, col: SummaryCollector, params: SystemParams) -> None:
    """The driven paths (the truth where the bag has it, else the measured state), the walkers'
    true tracks, and snapshots: footprints and each walker where it was at the same moment."""
    driven = np.asarray(col.truth if col.truth else col.state)
    src = "true" if col.truth else "measured"
    ax.plot(driven[:, IX], driven[:, IY], color="tab:blue", lw=2.0, label=f"driven, vehicle rear axle ({src})")
    tr_xy = G.trailer_xy(driven, params)
    ax.plot(tr_xy[:, 0], tr_xy[:, 1], color="tab:orange", lw=2.0, label=f"driven, trailer centre ({src})")
    n_walkers = max((len(w) for w in col.walkers), default=0)
    for j in range(n_walkers):
        tr = np.array([w[j] for w in col.walkers if len(w) > j])
        ax.plot(tr[:, 0], tr[:, 1], color="tab:purple", lw=1.4, alpha=0.7, label="walker, true" if j == 0 else None)
    step = max(1, len(driven) // 6)
    snaps = [i for i in range(0, len(driven), step) if len(driven) - 1 - i >= step / 2] + [len(driven) - 1]
    for i in snaps:
        s = driven[i]
        when = f"{col.t[min(i, len(col.t) - 1)]:.0f} s"
        ax.add_patch(Polygon(G.vehicle_footprint(s, params), closed=True, fc="none", ec="tab:blue", lw=0.7, alpha=0.7))
        ax.add_patch(
            Polygon(G.trailer_footprint(s, params), closed=True, fc="none", ec="tab:orange", lw=0.7, alpha=0.7)
        )
        ax.annotate(when, (s[IX], s[IY]), fontsize=7, color="tab:blue", xytext=(0, 9), textcoords="offset points")
        for x, y, r in col.walkers[i] if i < len(col.walkers) else ():
            ax.add_patch(Circle((x, y), r, fc="tab:purple", ec="tab:purple", alpha=0.3))
            ax.annotate(when, (x, y), fontsize=7, color="tab:purple", xytext=(0, 9), textcoords="offset points")


def _draw_over_time(axes: list, col: SummaryCollector, params: SystemParams) -> None:
    """Hitch angle (with the mechanical limit), speed and steering: measured and commanded."""
    t = np.asarray(col.t)
    meas = np.asarray(col.meas)
    cmd = np.asarray(col.cmd) if col.cmd else np.zeros((0, 3))
    a1, a2, a3 = axes
    a1.plot(t, np.degrees(col.hitch), color="tab:red", lw=1.2, label="measured")
    lim = math.degrees(params.hitch_limit_rad)
    for sgn in (1, -1):
        a1.axhline(sgn * lim, color="0.3", ls="--", lw=0.8, label="mechanical limit" if sgn == 1 else None)
    a1.set_title("hitch angle theta [deg]")
    a2.plot(t, meas[:, IV], color="tab:blue", lw=1.2, label="measured")
    a3.plot(t, np.degrees(meas[:, IDELTA]), color="tab:blue", lw=1.2, label="measured")
    if len(cmd):
        a2.plot(cmd[:, 0], cmd[:, 1], color="k", lw=0.8, alpha=0.7, drawstyle="steps-post", label="command")
        a3.plot(cmd[:, 0], np.degrees(cmd[:, 2]), color="k", lw=0.8, alpha=0.7, drawstyle="steps-post", label="command")
    a2.set_title("speed v [m/s]")
    a3.set_title("steering delta [deg]")
    for a in (a1, a2, a3):
        a.set_xlabel("time [s]")
        a.grid(True, lw=0.4, alpha=0.6)
        a.legend(fontsize=7, loc="best")


def write_run_summary(
    bag: str | os.PathLike, path: str | os.PathLike, params: SystemParams, result: dict[str, Any]
) -> Path:
    """Read ``bag`` (a ``nav run`` MCAP) and draw it into ``path``. Raises on an unreadable bag."""
    col = SummaryCollector()
    replay_mcap(Path(bag), col)
    return draw_summary(col, params, run_info_from_bag(bag_metadata(Path(bag))), result, Path(path))


__all__ = [
    "SUMMARY_NAME",
    "SummaryCollector",
    "draw_summary",
    "summary_figure",
    "towed_trailer_path",
    "write_run_summary",
]
