"""One trajectory: draw its conditions, drive the twin with the teleoperator, cut or regenerate.

Seeds: trajectory ``i`` of a dataset with seed ``S`` draws its conditions (friction, terrain, pushes,
noise, start heading) from ``SeedSequence(S, spawn_key=(i,))`` and attempt ``a`` of it draws the
twin and excitation seeds from ``SeedSequence(S, spawn_key=(i, a + 1))``. Every trajectory is
therefore a pure function of ``(config, i)``, whichever worker runs it and in whatever order, so a
dataset is identical for a seed whatever ``--workers`` is.

Trailer and payload are not random: index ``i`` takes entry ``i mod (n_trailers * n_payloads)`` of
the payload-major grid, trailers alternating, so every (trailer, payload) pair gets the same share.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin import names
from twin.compose import compile_model, deck_half_extent_m
from twin.config import FrictionPatch, NoiseConfig, PushConfig, TwinConfig
from twin.sim import Twin
from twin.state import IDELTA, INPUT_DIM, IOMEGA, IV, STATE_DIM, hitch_angle

try:
    import mujoco

    _BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
except ImportError:  # pragma: no cover
    _BADQACC = 0

from .config import DatagenConfig
from .excitation import Teleoperator
from .io import Trajectory


@dataclass(frozen=True)
class TrajectorySpec:
    """The conditions of trajectory ``index`` (fixed across regeneration attempts)."""

    index: int
    trailer: str
    payload_kg: float
    friction: float
    terrain: str
    push_rate_hz: float  # 0: no pushes
    push_force_n: float
    noise_scale: float
    start_yaw_rad: float
    # floor patches (x_min, x_max, y_min, y_max, friction) around the start
    friction_patches: tuple[tuple[float, float, float, float, float], ...] = ()
    payload_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # TwinConfig.payload_position_m

    @property
    def id(self) -> str:
        return f"{self.index:05d}"


@dataclass
class Event:
    """A jackknife / collision / instability that ended an attempt."""

    attempt: int
    step: int  # control tick at which it was detected
    reason: str  # "jackknife" | "collision" | "unstable" | "stall" (twin.health: drive wheels turn, body stands)
    detail: str = ""
    # what became of the attempt: "cut" (kept, shortened), "regenerate" (discarded, tried again),
    # "discard" (discarded, no attempts left)
    action: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class TrajectoryResult:
    index: int
    trajectory: Trajectory | None  # None: dropped
    events: list[Event] = field(default_factory=list)


def trajectory_spec(cfg: DatagenConfig, index: int) -> TrajectorySpec:
    grid = [(tr, p) for p in cfg.payloads_kg for tr in cfg.trailers]
    trailer, payload = grid[index % len(grid)]
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(index,)))
    r = cfg.randomisation
    w = np.asarray(r.terrain_weights, float)
    friction = float(rng.uniform(*r.friction_range))
    terrain = r.terrains[int(rng.choice(len(r.terrains), p=w / w.sum()))]
    push = bool(rng.random() < r.push_probability)
    push_rate = float(rng.uniform(*r.push_rate_hz_range))
    push_force = float(rng.uniform(*r.push_force_n_range))
    noise_scale = float(rng.uniform(*r.noise_scale_range))
    yaw = float(rng.uniform(-math.pi, math.pi)) if r.start_yaw_random else 0.0
    patches = []
    if rng.random() < r.friction_patch_probability and r.friction_patches_max > 0:
        spread = cfg.excitation.arena_radius_m
        for _ in range(int(rng.integers(1, r.friction_patches_max + 1))):
            side = float(rng.uniform(*r.friction_patch_size_m_range))
            cx, cy = (float(c) for c in rng.uniform(-spread, spread, size=2))
            patches.append(
                (
                    cx - side / 2,
                    cx + side / 2,
                    cy - side / 2,
                    cy + side / 2,
                    float(rng.uniform(*r.friction_patch_range)),
                )
            )
    # drawn last, so the draws above are those of datasets made before payload placement existed
    hx, hy = _deck_half_extent_m(trailer)
    fx, fy = (float(v) for v in rng.uniform(-r.payload_position_fraction, r.payload_position_fraction, size=2))
    height = float(rng.uniform(*r.payload_height_m_range))
    return TrajectorySpec(
        index,
        trailer,
        float(payload),
        friction,
        terrain,
        push_rate if push else 0.0,
        push_force if push else 0.0,
        noise_scale,
        yaw,
        tuple(patches),
        (fx * hx, fy * hy, height),
    )


@functools.cache
def _deck_half_extent_m(trailer: str) -> tuple[float, float]:
    """The trailer's deck half length / half width (read from its compiled MJCF, once per process)."""
    m, _ = compile_model(TwinConfig(trailer=trailer, lidar=False))
    return deck_half_extent_m(m)


def attempt_seeds(cfg: DatagenConfig, index: int, attempt: int) -> tuple[int, np.random.SeedSequence]:
    """(twin seed, excitation SeedSequence) of one attempt."""
    ss = np.random.SeedSequence(cfg.seed, spawn_key=(index, attempt + 1))
    twin_ss, exc_ss = ss.spawn(2)
    return int(twin_ss.generate_state(1, np.uint32)[0]), exc_ss


# --------------------------------------------------------------------------------------------
# twin configuration (the only place that knows TwinConfig's fields)


def check_twin_configs(cfg: DatagenConfig) -> None:
    """Build (not compile) every trajectory's TwinConfig: its validation names any bad value."""
    for i in range(cfg.trajectories):
        twin_config(cfg, trajectory_spec(cfg, i), 0)


def _scaled(dc: Any, scale: float) -> Any:
    """A copy of a frozen dataclass with every float field multiplied by ``scale``."""
    changes = {
        f.name: getattr(dc, f.name) * scale
        for f in dataclasses.fields(dc)
        if isinstance(getattr(dc, f.name), float) and not isinstance(getattr(dc, f.name), bool)
    }
    return dataclasses.replace(dc, **changes)


def twin_config(cfg: DatagenConfig, spec: TrajectorySpec, twin_seed: int):
    """The TwinConfig of one attempt: the spec's conditions, no LiDAR (datagen needs none)."""
    noise = _scaled(NoiseConfig(), spec.noise_scale)
    push = PushConfig(
        rate_hz=spec.push_rate_hz, force_n=spec.push_force_n, duration_s=cfg.randomisation.push_duration_s
    )
    patches = tuple(
        FrictionPatch(x_min=a, x_max=b, y_min=c, y_max=d, friction=f) for a, b, c, d, f in spec.friction_patches
    )
    kw: dict[str, Any] = dict(
        trailer=spec.trailer,
        payload_kg=spec.payload_kg,
        payload_position_m=spec.payload_position_m,
        friction=spec.friction,
        terrain=spec.terrain,
        start=(0.0, 0.0, spec.start_yaw_rad),
        seed=twin_seed,
        control_dt_s=cfg.control_dt_s,
        lidar=False,
        noise=noise,
        push=push,
        friction_patches=patches,
    )
    if cfg.physics_dt_s is not None:
        kw["physics_dt_s"] = cfg.physics_dt_s
    return TwinConfig(**kw)


def _as_jsonable(dc: Any) -> Any:
    d = dataclasses.asdict(dc) if dataclasses.is_dataclass(dc) and not isinstance(dc, type) else dc
    return json_safe(d)


def json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else str(float(x))
    if isinstance(x, np.integer):
        return int(x)
    return x


# --------------------------------------------------------------------------------------------
# rollout


@dataclass
class _Attempt:
    arrays: dict[str, np.ndarray]
    n: int  # rows recorded
    event: Event | None
    attrs: dict[str, Any]


def _rollout(cfg: DatagenConfig, spec: TrajectorySpec, attempt: int) -> _Attempt:
    twin_seed, exc_ss = attempt_seeds(cfg, spec.index, attempt)
    tcfg = twin_config(cfg, spec, twin_seed)
    tw = Twin(tcfg)
    p = tw.params
    home_xy, radius_m = arena(tw, cfg)
    op = Teleoperator(p, np.random.default_rng(exc_ss), cfg.excitation, cfg.control_dt_s, home_xy, radius_m)
    T = cfg.steps
    t = np.empty(T)
    state = np.empty((T, STATE_DIM))
    state_true = np.empty((T, STATE_DIM))
    u_cmd = np.empty((T, INPUT_DIM))
    u_meas = np.empty((T, INPUT_DIM))
    obs = tw.reset()
    event: Event | None = None
    n = 0
    for k in range(T):
        v, d = op.command(obs.t_s, obs.state, obs.hitch_angle_rad)
        t[k] = obs.t_s
        state[k] = obs.state
        state_true[k] = obs.state_true
        u_cmd[k, IV], u_cmd[k, IDELTA] = v, d
        u_meas[k] = obs.input_meas
        n = k + 1
        obs = tw.step(v, d)
        event = _check(tw, obs, p, attempt, k + 1)
        if event is not None:
            break
    attrs = {
        "seed": twin_seed,
        "attempt": attempt,
        "wheelbase_m": p.wheelbase_m,
        "l_fh_m": p.l_fh_m,
        "l_hr_m": p.l_hr_m,
        "hitch_limit_rad": p.hitch_limit_rad,
        "max_steer_rad": p.max_steer_rad,
        "trailer_mass_kg": p.trailer_mass_kg,
        "total_mass_kg": p.total_mass_kg,
        "physics_dt_s": p.timestep_s,
        "noise": _as_jsonable(tcfg.noise),
        "push": _as_jsonable(tcfg.push),
        "manoeuvres": op.manoeuvre_counts(),
        "hitch_guard_fraction": op.guard_fraction,
        "arena_xy_r_m": [home_xy[0], home_xy[1], radius_m],
    }
    arrays = dict(t=t, state=state, state_true=state_true, input=u_cmd, input_meas=u_meas)
    return _Attempt(arrays, n, event, attrs)


def arena(tw, cfg: DatagenConfig) -> tuple[tuple[float, float], float]:
    """Where the operator keeps the vehicle: the start on a flat floor, the heightfield's inscribed
    circle (less a margin) on a finite terrain. Read from the compiled model, not re-typed."""
    flat = ((0.0, 0.0), cfg.excitation.arena_radius_m)
    model = getattr(tw, "model", None)
    if model is None:
        return flat
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, names.GROUND_GEOM)
    if gid < 0 or model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_HFIELD:
        return flat
    half = model.hfield_size[model.geom_dataid[gid], :2]
    radius = max(float(min(half)) - cfg.excitation.arena_margin_m, 1.0)
    return (float(model.geom_pos[gid, 0]), float(model.geom_pos[gid, 1])), min(radius, cfg.excitation.arena_radius_m)


def _check(tw, obs, p, attempt: int, step: int) -> Event | None:
    """Why this attempt must stop after ``step`` (None: it may go on)."""
    x = obs.state_true
    # one sum is finite iff every term is (inf - inf is nan): cheaper than three isfinite passes
    if not math.isfinite(float(x.sum() + obs.state.sum() + obs.input_meas.sum())):
        return Event(attempt, step, "unstable", "non-finite state")
    data = getattr(tw, "data", None)
    if data is not None and data.warning[_BADQACC].number > 0:
        # MuJoCo reset the state after a bad acceleration: whatever follows is not this trajectory
        return Event(attempt, step, "unstable", "MuJoCo bad qacc (simulation reset)")
    if abs(x[IOMEGA]) > 20.0:
        return Event(attempt, step, "unstable", f"trailer yaw rate {x[IOMEGA]:.1f} rad/s")
    health = getattr(tw, "health_report", None)
    if health is not None:
        h = health()
        if h.stall:  # never kept as if it were driving: cut before it or regenerate, like a jackknife
            return Event(
                attempt,
                step,
                "stall",
                f"rim {h.rim_speed_m_s:.2f} m/s, body {h.body_speed_m_s:.2f} m/s for {h.stall_time_s:.1f} s",
            )
    rep = tw.collision_report()
    if rep.self_collision:
        th = hitch_angle(x)
        contacts = f"; contacts {','.join(rep.contacts[:3])}" if rep.contacts else ""
        return Event(attempt, step, "jackknife", f"theta {math.degrees(th):.1f} deg{contacts}")
    if rep.collision:
        return Event(attempt, step, "collision", ",".join(rep.contacts[:3]))
    return None


def generate_trajectory(cfg: DatagenConfig, index: int) -> TrajectoryResult:
    """Roll out trajectory ``index``; cut or regenerate it when it jackknifes, collides or stalls."""
    spec = trajectory_spec(cfg, index)
    margin = int(round(cfg.cut_margin_s / cfg.control_dt_s))
    min_keep = max(cfg.min_keep_steps, int(math.ceil(cfg.min_keep_fraction * cfg.steps)))
    events: list[Event] = []
    best: tuple[int, _Attempt] | None = None  # (rows kept, attempt)
    n_run = 0
    for attempt in range(cfg.max_attempts):
        att = _rollout(cfg, spec, attempt)
        n_run += 1
        if att.event is None:
            best = (att.n, att)
            break
        keep = max(att.event.step - margin, 0)
        if keep >= min_keep:
            att.event.action = "cut"
            events.append(att.event)
            best = (keep, att)
            break
        att.event.action = "regenerate" if attempt + 1 < cfg.max_attempts else "discard"
        events.append(att.event)
        if best is None or keep > best[0]:
            best = (keep, att)
    assert best is not None
    keep, att = best
    if att.event is not None and keep < cfg.min_keep_steps:
        return TrajectoryResult(index, None, events)
    if att.event is not None and att.event.action != "cut":
        # every attempt failed early: keep the longest remains, say so
        att.event.action = "cut"
    n = keep if att.event is not None else att.n
    arrays = {k: np.ascontiguousarray(a[:n]) for k, a in att.arrays.items()}
    attrs = {
        "trailer": spec.trailer,
        "payload_kg": spec.payload_kg,
        "payload_position_m": list(spec.payload_position_m),
        "friction": spec.friction,
        "terrain": spec.terrain,
        "index": index,
        "push_rate_hz": spec.push_rate_hz,
        "push_force_n": spec.push_force_n,
        "friction_patches": [list(p) for p in spec.friction_patches],
        "noise_scale": spec.noise_scale,
        "start_yaw_rad": spec.start_yaw_rad,
        **att.attrs,
        "attempts": n_run,
        "cut": att.event is not None,
        "cut_reason": att.event.reason if att.event is not None else "",
        "cut_event_step": att.event.step if att.event is not None else -1,
        "events": [e.to_dict() for e in events],
    }
    return TrajectoryResult(index, Trajectory(id=spec.id, attrs=attrs, **arrays), events)


__all__ = [
    "Event",
    "TrajectoryResult",
    "TrajectorySpec",
    "attempt_seeds",
    "check_twin_configs",
    "generate_trajectory",
    "trajectory_spec",
    "twin_config",
]
