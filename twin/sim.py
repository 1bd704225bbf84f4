"""The digital twin: HUNTER SE + trailer + payload in a scene, stepped at the control rate.

``Twin(cfg).step(v, delta)`` holds the command for ``control_dt_s`` (physics at ``physics_dt_s``,
low-level loops at ``low_level_rate_hz``) and returns an ``Observation`` at the end of the step.
State x = [x_f, y_f, psi, zeta, omega_zeta] (paper Sec. IV-A, names in twin.state).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import cast

import mujoco
import numpy as np

from twin import names as tn
from twin.castors import WheelLoads, apply_castor_friction
from twin.collision import CollisionMonitor, CollisionReport
from twin.compose import (
    apply_friction,
    apply_payload,
    compile_model,
    ground_contact_friction,
    ground_friction_index,
    set_ground_contact_friction,
    static_loads_n,
)
from twin.config import LIMIT_HITCH_MARGIN_RAD, LIMIT_SPEED_FACTOR, TwinConfig, validate
from twin.errors import TwinConfigError, TwinDivergedError
from twin.gap import grip_patches
from twin.health import HealthMonitor, HealthReport
from twin.latency import RobotErrors, lidar_pose_of
from twin.lidar import Lidar
from twin.lowlevel import LowLevel, central_angle
from twin.obstacles import WaypointPath
from twin.params import SystemParams, params_from_model
from twin.sensors import SensorNoise
from twin.slider import Slider
from twin.state import IOMEGA, IPSI, IX, IY, IZETA, STATE_DIM
from twin.supports import apply_tyre_stiffness

assert (IX, IY, IPSI, IZETA, IOMEGA) == (0, 1, 2, 3, 4)  # Twin._observe builds the state in this order

__all__ = ["Twin", "Observation", "LaserScan", "CollisionReport", "HealthReport"]

# MuJoCo resets the whole simulation (time back to 0) when it meets NaN/inf/huge values in
# qpos/qvel/qacc; the twin refuses to go on instead (TwinDivergedError). Their counters in
# data.warning are read once per control tick.
_RESET_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
_W_QPOS, _W_QVEL, _W_QACC = (int(k) for k in _RESET_WARNINGS)
_MJ_LOG = logging.getLogger("twin.mujoco")
_last_mujoco_warning: list[str] = [""]


def _mujoco_warning(text: str) -> None:
    # MuJoCo's default prints every warning and appends it to MUJOCO_LOG.TXT in the working folder;
    # the twin keeps the last one (reported by TwinDivergedError) and logs at debug level.
    _last_mujoco_warning[0] = text.strip()
    _MJ_LOG.debug("%s", text.strip())


def quiet_mujoco_warnings() -> None:
    """Route MuJoCo's warnings to the ``twin.mujoco`` logger (no MUJOCO_LOG.TXT). Idempotent."""
    mujoco.set_mju_user_warning(_mujoco_warning)


SETTLE_S = 0.4  # physics run at reset (zero command) so wheels and trailer rest on the ground at t = 0


@dataclass(frozen=True)
class LaserScan:
    t_s: float
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges: np.ndarray  # (n,), inf for no return, in the LiDAR frame
    lidar_pose: tuple[float, float, float]  # (x_m, y_m, yaw_rad) of the LiDAR in world at scan time


@dataclass(frozen=True)
class Observation:
    t_s: float
    state: np.ndarray  # (5,) measured: SLAM pose + hitch IMU
    state_true: np.ndarray  # (5,) ground truth
    input_cmd: np.ndarray  # (2,) [v, delta] being applied (after clipping to the limits)
    input_meas: np.ndarray  # (2,) measured [v (rear wheel speeds), delta (steer joints)]
    hitch_angle_rad: float  # measured theta = psi - zeta
    imu_yaw_rad: float
    imu_yaw_rate_rad_s: float
    scan: LaserScan | None


def _yaw_of(xmat: np.ndarray) -> float:
    return math.atan2(xmat[3], xmat[0])  # heading of the body x axis (row-major 3x3)


_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    """Scalar twin.state.wrap_angle (to (-pi, pi]) without numpy overhead; runs every step."""
    w = math.remainder(a, _TWO_PI)
    return math.pi if w == -math.pi else w


class Twin:
    def __init__(self, cfg: TwinConfig) -> None:
        quiet_mujoco_warnings()
        self.cfg = cfg
        self.model, self.ids = compile_model(cfg)
        self.data = mujoco.MjData(self.model)
        m, ids = self.model, self.ids
        mujoco.mj_setConst(m, self.data)
        apply_tyre_stiffness(m)
        self.params: SystemParams = params_from_model(m, cfg.trailer, cfg.control_dt_s)
        p = self.params
        self._n_physics = round(cfg.control_dt_s / cfg.physics_dt_s)
        self._n_sub = max(1, round(cfg.control_dt_s * cfg.low_level_rate_hz))
        self._sub_steps = self._n_physics // self._n_sub
        self._scan_every = max(1, round(1.0 / (cfg.lidar_rate_hz * cfg.control_dt_s)))
        self._low = LowLevel(
            m,
            self.data,
            ids,
            p.wheelbase_m,
            p.front_track_m,
            p.rear_track_m,
            p.wheel_radius_m,
            p.max_steer_rate_rad_s,
            tn.numeric(m, tn.NUM_MAX_ACCEL),
            tn.numeric(m, tn.NUM_DRIVE_KI),
            tn.numeric(m, tn.NUM_DRIVE_I_MAX),
            cfg.control_dt_s / self._n_sub,
        )
        # near the limits (hitch at its stop, the vehicle above its commanded speed limit) each physics step is
        # divided into cfg.limit_substeps (docs/twin.md "Physics step: limits")
        self._fine = cfg.limit_substeps
        self._dt = float(m.opt.timestep)
        self._dt_fine = self._dt / self._fine
        self._fine_hitch_rad = p.hitch_limit_rad - LIMIT_HITCH_MARGIN_RAD
        # the 4 ms step is validated to 10 % above the commanded speed limit (tests/test_twin_tyre.py)
        self._fine_speed2 = (LIMIT_SPEED_FACTOR * p.max_speed_m_s) ** 2
        self._root_dof = ids.root_dof
        self._errors: RobotErrors | None = None  # twin.latency (cfg.errors), built in reset()
        self._lidar = (
            Lidar(m, ids.lidar_site, cfg.lidar_beams, cfg.lidar_range_min_m, cfg.lidar_range_max_m)
            if cfg.lidar
            else None
        )
        self._paths = [WaypointPath(o) for o in cfg.dynamic]
        self._collisions = CollisionMonitor(
            m, ids, p.hitch_limit_rad, tuple(o.speed for o in cfg.dynamic), cfg.control_dt_s
        )
        self._patch_geoms = np.array(ids.ground_contact_geoms, dtype=int)
        self._material_scale = ground_contact_friction(m, ids, 1.0)  # material factor per contact geom
        self._patch_scale: list[float] = self._material_scale.tolist()
        # the specimen's grip patches (twin.gap; None for a uniform floor), drawn with the seed the model was built with
        self._grip = grip_patches(cfg.gap, cfg.seed)
        self._patches = bool(cfg.friction_patches) or self._grip is not None
        self._health = HealthMonitor(cfg.control_dt_s)
        self._drive_tyres = [m.geom(n).id for n in tn.REAR_TYRE_GEOMS]
        # drive-tyre slot (0 left, 1 right) of each geom id, -1 for every other geom: finds the drive
        # tyres' contacts in one array lookup instead of a Python pass over every contact
        self._drive_slot = np.full(m.ngeom, -1, dtype=np.int64)
        self._drive_slot[self._drive_tyres] = np.arange(len(self._drive_tyres))
        self._drive_slot_list: list[int] = self._drive_slot.tolist()
        self._drive_bodies = [int(m.geom_bodyid[g]) for g in self._drive_tyres]
        self._drive_roots = [int(m.body_rootid[b]) for b in self._drive_bodies]
        self._tyre_slots = np.array(ids.trailer_tyre_slots, dtype=np.int64)
        # live views (MjData's arrays keep their memory for its lifetime; mj_resetData zeros in place)
        self._warning_number = self.data.warning.number
        self._gc_index = ground_friction_index(ids)
        # what _apply_tyre_load_friction writes (set_ground_contact_friction's arrays, as views and lists)
        self._gc_owner_list: list[int] = self._gc_index[2].tolist()
        self._geom_mu = m.geom_friction[:, 0]
        self._pair_mu = m.pair_friction[:, :2]
        self._tyre_slots_list: list[int] = self._tyre_slots.tolist()
        self._material_scale_list: list[float] = self._material_scale.tolist()
        # per trailer-tyre slot: (slot, its geom, its pairs): the entries a control step's friction write touches
        gc_geoms, gc_pairs = self._gc_index[0].tolist(), self._gc_index[1].tolist()
        self._tyre_friction_targets = [
            (s, gc_geoms[s], [p for p, o in zip(gc_pairs, self._gc_owner_list, strict=True) if o == s])
            for s in self._tyre_slots_list
        ]
        self._wheel_loads = WheelLoads(m, ids.trailer_wheels, self._settled_wheel_loads())
        # sliding feet (storage box): isotropic dry friction refreshed at the low-level rate (twin.slider)
        self.slider: Slider | None = Slider(m, ids.sliding_feet) if ids.sliding_feet.geoms else None
        self.reset()

    # ------------------------------------------------------------------ parametric variation
    def set_payload(self, payload_kg: float, position_m: tuple[float, float, float] | None = None) -> None:
        """Change the payload (mass, and position on the deck: see TwinConfig.payload_position_m) without
        recompiling (call reset() afterwards for a clean start)."""
        # validate() below refuses a position that is not 3 numbers
        pos = (
            self.cfg.payload_position_m
            if position_m is None
            else cast(tuple[float, float, float], tuple(float(v) for v in position_m))
        )
        new_cfg = dataclasses.replace(self.cfg, payload_kg=float(payload_kg), payload_position_m=pos)
        validate(new_cfg)
        loads = apply_payload(self.model, self.ids, new_cfg.payload_kg, new_cfg.payload_position_m)
        self.cfg = new_cfg
        mujoco.mj_setConst(self.model, self.data)
        apply_tyre_stiffness(self.model)
        self.params = params_from_model(self.model, self.cfg.trailer, self.cfg.control_dt_s)
        self._wheel_loads = WheelLoads(self.model, self.ids.trailer_wheels, loads)

    def _settled_wheel_loads(self) -> np.ndarray:
        return apply_castor_friction(
            self.model, self.ids.trailer_wheels, self.ids.root_qpos, float(self.model.geom(tn.TYRE_GEOM).size[0])
        )

    def static_loads_n(self) -> dict[str, float]:
        """Support forces (N) at rest on a flat floor: each trailer wheel/foot and "hitch" (twin.compose)."""
        return static_loads_n(self.model, self.ids)

    def set_friction(self, friction: float) -> None:
        self.cfg = dataclasses.replace(self.cfg, friction=float(friction))
        apply_friction(self.model, self.ids, self.cfg.friction)
        self._apply_tyre_load_friction()

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None) -> Observation:
        cfg, m, d, ids = self.cfg, self.model, self.data, self.ids
        if seed is not None:
            self.cfg = cfg = dataclasses.replace(cfg, seed=int(seed))
        self._rng = np.random.default_rng(np.random.SeedSequence([int(cfg.seed), 0x5EED]))
        self._noise = SensorNoise(cfg.noise, self._rng, cfg.control_dt_s)
        mujoco.mj_resetData(m, d)
        x0, y0, yaw0 = cfg.start
        q = ids.root_qpos
        z0 = self.params.wheel_radius_m + (0.015 if cfg.terrain == "bumpy" else 0.0005)
        d.qpos[q : q + 3] = (x0, y0, z0)
        d.qpos[q + 3 : q + 7] = (math.cos(yaw0 / 2), 0.0, 0.0, math.sin(yaw0 / 2))
        if abs(cfg.start_hitch_rad) >= self.params.hitch_limit_rad:
            raise TwinConfigError(
                f"start_hitch_rad {cfg.start_hitch_rad} is at or beyond the hitch stop "
                f"(+-{self.params.hitch_limit_rad} rad)"
            )
        d.qpos[ids.hitch_yaw_qpos] = -cfg.start_hitch_rad  # hitch_yaw is zeta - psi = -theta
        if cfg.random_castors:
            for qa in ids.swivel_qpos:
                d.qpos[qa] = self._rng.uniform(-math.pi, math.pi)
        self._low.reset()
        apply_friction(m, ids, cfg.friction)
        self._wheel_loads.reset()
        self._apply_tyre_load_friction()
        if self.slider is not None:
            self.slider.reset()
        self._update_dynamic(0.0)
        self._low.update(0.0, 0.0)
        mujoco.mj_step(m, d, nstep=round(SETTLE_S / cfg.physics_dt_s))
        self._check_diverged("settling at reset")
        d.time = 0.0
        self._update_dynamic(0.0)
        self._k = 0
        self._push_left = 0
        self._push_force = np.zeros(3)
        d.xfrc_applied[:] = 0.0
        self._cmd = (0.0, 0.0)
        self._collisions.reset()
        self._health.reset()
        self._refresh_kinematics()
        # unwrapped yaws continue from the configured start yaw (which may lie outside (-pi, pi])
        self._psi = yaw0 + _wrap(_yaw_of(d.xmat[ids.base_body]) - yaw0)
        self._zeta = yaw0 + _wrap(_yaw_of(d.xmat[ids.trailer_body]) - yaw0)
        self._errors = None
        if cfg.errors.enabled:
            self._errors = RobotErrors(
                cfg.errors, cfg.control_dt_s / self._n_sub, self._n_sub, cfg.seed, self.params.max_steer_rate_rad_s
            )
        return self._observe()

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def step(self, v_cmd: float, delta_cmd: float) -> Observation:
        p, m, d = self.params, self.model, self.data
        v, delta = float(v_cmd), float(delta_cmd)
        if not (math.isfinite(v) and math.isfinite(delta)):
            raise ValueError(f"command must be finite, got v={v_cmd!r}, delta={delta_cmd!r}")
        v = min(max(v, -p.max_speed_m_s), p.max_speed_m_s)  # commands are clipped to the limits
        delta = min(max(delta, -p.max_steer_rad), p.max_steer_rad)
        self._cmd = (v, delta)
        self._apply_push()
        self._collisions.begin_step(d)
        low, nsub, sub = self._low, self._n_sub, self._sub_steps
        dynamic, patches = bool(self._paths), self._patches
        mon, err, slider = self._collisions, self._errors, self.slider
        tyres = self._wheel_loads if len(self._wheel_loads.tyres.tilt_eq) else None
        for _ in range(nsub):
            if tyres is not None:  # castor tyres' straight tangent for the rolling direction now (twin.tyre)
                tyres.refresh_tyres(d)
            if err is None:
                low.update(v, delta)
            else:  # twin.latency: the command sent some sub-steps ago, through the servo lag
                low.update(*err.setpoint(v, delta))
            if dynamic:
                self._update_dynamic(d.time)
            if patches:
                self._update_patches()
            if slider is not None:
                slider.refresh(d)
            if self._fine > 1 and self._near_limit(d):
                m.opt.timestep = self._dt_fine
                mujoco.mj_step(m, d, nstep=sub * self._fine)
                m.opt.timestep = self._dt
            else:
                mujoco.mj_step(m, d, nstep=sub)
            if mon.active:  # contacts can matter in this control step (CollisionMonitor.begin_step)
                mon.latch(d)
            if err is not None:  # positions of this instant (mj_step leaves them a physics step behind)
                self._refresh_kinematics()
                self._record_truth(err)
        self._check_diverged(None)  # the time of this step, formatted only if it diverged
        self._k += 1
        self._refresh_kinematics()
        self._update_health_and_loads()
        return self._observe()

    # ------------------------------------------------------------------ internals
    def _near_limit(self, d: mujoco.MjData) -> bool:
        """The hitch within LIMIT_HITCH_MARGIN_RAD of its stop, or the vehicle above LIMIT_SPEED_FACTOR x its speed
        limit."""
        if abs(d.qpos[self.ids.hitch_yaw_qpos]) > self._fine_hitch_rad:
            return True
        q, r = d.qvel, self._root_dof
        return q[r] * q[r] + q[r + 1] * q[r + 1] > self._fine_speed2

    def _check_diverged(self, when: str | None) -> None:
        """``when``: where in the episode (None: the end of the control step being taken)."""
        wn = self._warning_number
        if wn[_W_QPOS] or wn[_W_QVEL] or wn[_W_QACC]:  # scalar reads: cheaper than a fancy index + any()
            if when is None:
                when = f"t = {(self._k + 1) * self.cfg.control_dt_s:.2f} s"
            raise TwinDivergedError(
                f"twin simulation diverged ({when}, {self.cfg.trailer}, {self.cfg.payload_kg:g} kg): MuJoCo reset "
                f"it ({_last_mujoco_warning[0].split('. ')[0] or 'unstable'}); the configuration is not physical"
            )

    def _update_health_and_loads(self) -> None:
        """Once per control step: the health monitor, and the trailer wheels' friction from their actual
        contact loads (twin.castors.WheelLoads; 10 Hz at the default control rate)."""
        d, ids = self.data, self.ids
        q = d.qvel
        r = self.params.wheel_radius_m
        rim = 0.5 * r * (q.item(ids.rear_wheel_dof[0]) + q.item(ids.rear_wheel_dof[1]))
        xm, b = d.xmat, ids.base_body
        a = ids.root_dof
        # free joint: world linear velocity of base, along its heading
        body = q.item(a) * xm.item(b, 0) + q.item(a + 1) * xm.item(b, 3) + q.item(a + 2) * xm.item(b, 6)
        con = d.contact  # the contacts now (d.ncon of them), read once for the drive slip and the tyre loads
        pairs = con.geom.tolist()
        self._health.update(float(d.time), rim, body, self._drive_slip_m_s(abs(rim - body), con, pairs))
        if ids.trailer_wheels.tyre_geoms:
            self._wheel_loads.refresh(d, pairs)
            self._apply_tyre_load_friction(full=False)

    def _drive_slip_m_s(
        self, off_ground_m_s: float, con: mujoco._structs._MjContactList, pairs: list[list[int]]
    ) -> float:
        """Mean tangential speed of the drive tyres' material at their ground contacts (twin.health); ``con``: the
        contacts now (``d.contact``), ``pairs``: their geom pairs (``con.geom.tolist()``)."""
        d = self.data
        slip = [off_ground_m_s, off_ground_m_s]
        if not pairs:
            return off_ground_m_s
        slot_of = self._drive_slot_list
        pos, frame, cvel, com = con.pos, con.frame, d.cvel, d.subtree_com
        for i, (g1, g2) in enumerate(pairs):
            k = slot_of[g2]  # drive-tyre slot, geom2 checked first, then geom1; -1: not a drive tyre
            if k < 0:
                k = slot_of[g1]
                if k < 0:
                    continue
            b = self._drive_bodies[k]
            w0, w1, w2, u0, u1, u2 = cvel[b].tolist()
            p0, p1, p2 = pos[i].tolist()
            c0, c1, c2 = com[self._drive_roots[k]].tolist()
            r0, r1, r2 = p0 - c0, p1 - c1, p2 - c2
            # velocity of the tyre material at the contact point: v + w x r, less its normal part; Python
            # floats (a contact or two per tyre): the same operations as the numpy expressions they replace
            v0, v1, v2 = u0 + (w1 * r2 - w2 * r1), u1 + (w2 * r0 - w0 * r2), u2 + (w0 * r1 - w1 * r0)
            n0, n1, n2 = frame[i, :3].tolist()
            vn = v0 * n0 + v1 * n1 + v2 * n2
            t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
            slip[k] = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        return 0.5 * (slip[0] + slip[1])

    def _apply_tyre_load_friction(self, full: bool = True) -> None:
        """Load-sensitive friction of the trailer tyres (twin.castors): scales their material factor.

        ``full``: write every ground-contact geom's coefficient (after apply_friction: reset, set_friction);
        otherwise (every control step) only the trailer tyres' and their pairs', the only ones whose factor
        moved: the others keep the numbers the last full write gave them."""
        slots = self._tyre_slots_list
        if not slots:
            return
        # Python floats on a few geoms (runs every control step): the same products as the numpy form
        # (material factor x load factor, then x floor friction)
        scale = self._material_scale_list.copy()
        for s, f in zip(slots, self._wheel_loads.mu_factors(), strict=True):
            scale[s] *= f
        self._patch_scale = scale  # friction patches (_update_patches) scale their coefficients by it
        if self._patches:
            return
        fr = self.cfg.friction
        geom_mu, pair_mu = self._geom_mu, self._pair_mu
        if full:
            mu = [fr * x for x in scale]
            geoms, pairs, owner = self._gc_index
            geom_mu[geoms] = mu
            pair_mu[pairs] = [(mu[o], mu[o]) for o in self._gc_owner_list]
            return
        for s, g, tyre_pairs in self._tyre_friction_targets:  # element writes: a few us less than the fancy ones
            mu_s = fr * scale[s]
            geom_mu[g] = mu_s
            for p in tyre_pairs:
                pair_mu[p] = mu_s  # both tangential coefficients

    def _refresh_kinematics(self) -> None:
        """Positions/velocities of the current qpos/qvel (mj_step leaves them one physics step behind)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)

    def _update_dynamic(self, t_s: float) -> None:
        d = self.data
        for path, mid, o in zip(self._paths, self.ids.dynamic_mocap, self.cfg.dynamic, strict=False):
            x, y = path.position(t_s)
            d.mocap_pos[mid] = (x, y, o.height_m / 2)

    def _update_patches(self) -> None:
        m, d = self.model, self.data
        g = self._patch_geoms
        xy = d.geom_xpos[g, :2]
        mu = np.full(len(g), self.cfg.friction)
        for patch in self.cfg.friction_patches:
            inside = (
                (xy[:, 0] >= patch.x_min)
                & (xy[:, 0] <= patch.x_max)
                & (xy[:, 1] >= patch.y_min)
                & (xy[:, 1] <= patch.y_max)
            )
            mu[inside] = patch.friction
        if self._grip is not None:  # the specimen's grip patches scale whatever floor is there (twin.gap)
            mu *= [self._grip.factor_at(x, y) for x, y in xy.tolist()]
        set_ground_contact_friction(m, self.ids, mu * np.array(self._patch_scale), self._gc_index)

    def _apply_push(self) -> None:
        pc, d, tb = self.cfg.push, self.data, self.ids.trailer_body
        if self._push_left > 0:
            self._push_left -= 1
            if self._push_left == 0:
                d.xfrc_applied[tb, :3] = 0.0
            return
        if pc.rate_hz <= 0:
            return
        u = self._rng.random(2)  # always two draws: keeps the stream aligned
        if u[0] < 1.0 - math.exp(-pc.rate_hz * self.cfg.control_dt_s):
            ang = 2 * math.pi * u[1]
            self._push_force = np.array([pc.force_n * math.cos(ang), pc.force_n * math.sin(ang), 0.0])
            self._push_left = max(1, round(pc.duration_s / self.cfg.control_dt_s))
            d.xfrc_applied[tb, :3] = self._push_force

    def _record_truth(self, errors: RobotErrors) -> None:
        """One sample of the true signals for twin.latency's sensor path at ``d.time`` (kinematics refreshed)."""
        d, ids, p = self.data, self.ids, self.params
        psi = self._psi + _wrap(_yaw_of(d.xmat[ids.base_body]) - self._psi)
        zeta = self._zeta + _wrap(_yaw_of(d.xmat[ids.trailer_body]) - self._zeta)
        qvel = d.qvel
        v = 0.5 * p.wheel_radius_m * (qvel[ids.rear_wheel_dof[0]] + qvel[ids.rear_wheel_dof[1]])
        delta = central_angle(d.qpos[ids.steer_qpos[0]], d.qpos[ids.steer_qpos[1]], p.wheelbase_m, p.front_track_m)
        pos = d.xpos[ids.base_body]
        lp = lidar_pose_of(d, ids.lidar_site) if self._lidar is not None else (0.0, 0.0, 0.0)
        errors.record(
            float(d.time),
            float(pos[0]),
            float(pos[1]),
            psi,
            zeta,
            float(d.cvel[ids.trailer_body, 2]),
            _wrap(psi - zeta),
            v,
            delta,
            lp,
        )

    def state_true(self) -> np.ndarray:
        """Ground-truth x = [x_f, y_f, psi, zeta, omega_zeta] (psi, zeta unwrapped) at the current time."""
        d, ids = self.data, self.ids
        x = np.empty(STATE_DIM)
        pos = d.xpos[ids.base_body]
        x[IX], x[IY] = pos[0], pos[1]
        x[IPSI] = self._psi
        x[IZETA] = self._zeta
        x[IOMEGA] = d.cvel[ids.trailer_body, 2]  # world-z angular velocity of the trailer body
        return x

    def _observe(self) -> Observation:
        # scalar reads as Python floats (.item): the same numbers as numpy scalars, without their per-operation cost
        d, ids, p = self.data, self.ids, self.params
        xm = d.xmat
        b, tb = ids.base_body, ids.trailer_body
        self._psi += _wrap(math.atan2(xm.item(b, 3), xm.item(b, 0)) - self._psi)  # continue unwrapped angles
        self._zeta += _wrap(math.atan2(xm.item(tb, 3), xm.item(tb, 0)) - self._zeta)
        if self._errors is not None:
            self._record_truth(self._errors)  # the exact end-of-step sample (replaces the last sub-step's)
        pos = d.xpos
        x_m, y_m, omega = pos.item(b, 0), pos.item(b, 1), d.cvel.item(tb, 2)  # as state_true()
        psi, zeta = self._psi, self._zeta
        xt = np.array((x_m, y_m, psi, zeta, omega))  # (IX, IY, IPSI, IZETA, IOMEGA) = (0, ..., 4)
        theta = _wrap(psi - zeta)
        qvel, qpos = d.qvel, d.qpos
        v_true = 0.5 * p.wheel_radius_m * (qvel.item(ids.rear_wheel_dof[0]) + qvel.item(ids.rear_wheel_dof[1]))
        delta_true = central_angle(
            qpos.item(ids.steer_qpos[0]), qpos.item(ids.steer_qpos[1]), p.wheelbase_m, p.front_track_m
        )
        if self._errors is None:
            meas, theta_m, imu_yaw, imu_rate, vm, dm = self._noise.measure(
                x_m, y_m, psi, zeta, omega, theta, v_true, delta_true
            )
        else:  # twin.latency: what the sensors deliver now is the truth of some time ago
            meas, theta_m, imu_yaw, imu_rate, vm, dm = self._noise.measure(*self._errors.measured_truth(float(d.time)))
        scan = None
        scan_t = float(d.time)
        if self._lidar is not None and self._k % self._scan_every == 0:
            if self._errors is None:
                ranges, pose = self._lidar.scan(d)
            else:
                ranges, pose, scan_t = self._errors.scan(self._lidar, self.model, d, scan_t)
            sigma = self.cfg.noise.lidar_range_m
            if sigma > 0:  # ranges + sigma * N(0, 1), computed in the draws' own array (the same numbers)
                noisy = self._rng.standard_normal(ranges.shape)
                noisy *= sigma
                noisy += ranges
                ranges = noisy
            lid = self._lidar
            scan = LaserScan(
                t_s=scan_t,
                angle_min_rad=lid.angle_min_rad,
                angle_increment_rad=lid.angle_increment_rad,
                range_min_m=lid.range_min_m,
                range_max_m=lid.range_max_m,
                ranges=ranges,
                lidar_pose=pose,
            )
        return Observation(
            t_s=float(d.time),
            state=meas,
            state_true=xt,
            input_cmd=np.array(self._cmd),
            input_meas=np.array([vm, dm]),
            hitch_angle_rad=_wrap(theta_m),
            imu_yaw_rad=float(imu_yaw),
            imu_yaw_rate_rad_s=float(imu_rate),
            scan=scan,
        )

    def collision_report(self) -> CollisionReport:
        """Ground truth since the previous step: contacts latched at the low-level rate + clearance now."""
        return self._collisions.report(self.data)

    def health_report(self) -> HealthReport:
        """Stall / drive-wheel slip (twin.health), latched since reset."""
        return self._health.report()

    def wheel_loads_n(self) -> np.ndarray:
        """Trailer tyre normal loads (N) used by the friction laws now (order: ids.trailer_wheels)."""
        return self._wheel_loads.loads_n.copy()

    def hitch_angle_true(self) -> float:
        return _wrap(self._psi - self._zeta)

    def drive_effort_nm(self) -> float:
        """Sum of |rear-wheel drive torque| now (P + I parts), Nm."""
        f = self.data.actuator_force
        ids = self.ids
        return float(
            abs(f[ids.drive_p_act[0]] + f[ids.drive_i_act[0]]) + abs(f[ids.drive_p_act[1]] + f[ids.drive_i_act[1]])
        )
