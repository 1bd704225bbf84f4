"""The one parameter record of a composed vehicle-trailer system.

Every geometric or physical number that another package needs (the MPC, the planner, training)
comes from here, and ``system_params`` reads it from the compiled MJCF, so there is one source of
truth: the model files in ``assets/mjcf``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from twin import names as tn
from twin import paper


@dataclass(frozen=True)
class SystemParams:
    trailer: str
    wheelbase_m: float
    front_track_m: float
    rear_track_m: float
    wheel_radius_m: float
    l_fh_m: float  # rear axle -> hitch, along -e_psi
    l_hr_m: float  # hitch -> trailer reference point (footprint centre), along -e_zeta
    max_steer_rad: float  # central (virtual) steering angle limit
    max_steer_rate_rad_s: float
    max_speed_m_s: float
    hitch_limit_rad: float  # mechanical limit of |theta|
    vehicle_mass_kg: float
    trailer_mass_kg: float  # empty trailer incl. tow bar and wheels
    payload_kg: float
    total_mass_kg: float
    timestep_s: float  # physics step
    control_dt_s: float  # command hold / sensor rate
    vehicle_length_m: float
    vehicle_width_m: float
    vehicle_rear_overhang_m: float  # rear axle -> rear bumper
    trailer_length_m: float
    trailer_width_m: float
    # hitch -> the trailer's rigid axle (site ``axle``: the midpoint of its two fixed wheels), along
    # -e_zeta: the point a rigid-axle trailer pivots about (no side slip there). None: no rigid axle
    # (four castors, skids); the kinematic trailer then pivots about the footprint centre (l_hr_m).
    l_axle_m: float | None = None
    max_accel_m_s2: float | None = None  # the drive's speed ramp (|dv/dt| bound of the low level)

    @property
    def l_pivot_m(self) -> float:
        """hitch -> the point without side slip of the planner's kinematic trailer: the rigid axle
        where the trailer has one, else the footprint centre."""
        return float(self.l_axle_m) if self.l_axle_m is not None else float(self.l_hr_m)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def params_from_model(m, trailer: str, control_dt_s: float) -> SystemParams:
    """Read every geometric/physical number from a compiled twin model (the single source of truth)."""
    import numpy as np

    def bpos(name: str) -> np.ndarray:
        return m.body_pos[m.body(name).id]  # relative to the parent body (the chassis for wheels)

    fl, fr = bpos(tn.FRONT_STEER_BODIES[0]), bpos(tn.FRONT_STEER_BODIES[1])
    rl, rr = bpos(tn.REAR_WHEEL_BODIES[0]), bpos(tn.REAR_WHEEL_BODIES[1])
    chassis = m.geom(tn.CHASSIS_GEOM)
    footprint = m.geom(tn.TRAILER_FOOTPRINT_GEOM)
    yaw_range = m.jnt_range[m.joint(tn.HITCH_YAW_JOINT).id]
    # masses rounded to 1 ug so sums are exact to print (20 kg of plates adds exactly 20 kg)
    vehicle_mass = round(sum(float(m.body_mass[b]) for b in range(m.nbody) if m.body(b).name.startswith(tn.VEHICLE)), 9)
    payload = round(float(m.body_mass[m.body(tn.PLATE_BODY).id]), 9)
    trailer_mass = round(sum(float(m.body_mass[b]) for b in range(m.nbody) if m.body(b).name.startswith(tn.TRAILER)), 9)
    return SystemParams(
        trailer=trailer,
        wheelbase_m=float(0.5 * (fl[0] + fr[0]) - 0.5 * (rl[0] + rr[0])),
        front_track_m=float(abs(fl[1] - fr[1])),
        rear_track_m=float(abs(rl[1] - rr[1])),
        wheel_radius_m=float(m.geom(tn.TYRE_GEOM).size[0]),
        l_fh_m=float(-m.site(tn.HITCH_SITE).pos[0]),
        l_hr_m=float(-m.site(tn.TRAILER_CENTRE_SITE).pos[0]),
        max_steer_rad=tn.numeric(m, tn.NUM_MAX_STEER),
        max_steer_rate_rad_s=tn.numeric(m, tn.NUM_MAX_STEER_RATE),
        max_speed_m_s=tn.numeric(m, tn.NUM_MAX_SPEED),
        hitch_limit_rad=float(min(-yaw_range[0], yaw_range[1])),
        vehicle_mass_kg=vehicle_mass,
        trailer_mass_kg=trailer_mass,
        payload_kg=payload,
        total_mass_kg=round(vehicle_mass + trailer_mass + payload, 9),
        timestep_s=float(m.opt.timestep),
        control_dt_s=float(control_dt_s),
        vehicle_length_m=float(2 * chassis.size[0]),
        vehicle_width_m=float(2 * chassis.size[1]),
        vehicle_rear_overhang_m=float(chassis.size[0] - chassis.pos[0]),
        trailer_length_m=float(2 * footprint.size[0]),
        trailer_width_m=float(2 * footprint.size[1]),
        l_axle_m=_axle_m(m),
        max_accel_m_s2=tn.numeric(m, tn.NUM_MAX_ACCEL),
    )


def _axle_m(m) -> float | None:
    """hitch -> rigid axle from the trailer's ``axle`` site (None when the trailer has none)."""
    try:
        site = m.site(tn.TRAILER_AXLE_SITE)
    except KeyError:
        return None
    return float(-site.pos[0])


def system_params(
    trailer: str,
    payload_kg: float = 0.0,
    *,
    control_dt_s: float = paper.CONTROL_DT_S,
    physics_dt_s: float | None = None,
) -> SystemParams:
    """SystemParams of the composed vehicle + ``trailer`` + payload, read from the compiled MJCF.

    ``physics_dt_s`` None: the twin's default step (``twin.config.PHYSICS_DT_S``). Raises
    twin.errors.TwinConfigError (one line listing valid values) on an unknown trailer or a negative payload.
    """
    # lazy: SystemParams stays import-light (twin.geometry, the planner); compiling imports MuJoCo
    from twin import compose, config

    if physics_dt_s is None:
        physics_dt_s = config.PHYSICS_DT_S
    cfg = config.TwinConfig(
        trailer=trailer, payload_kg=float(payload_kg), control_dt_s=control_dt_s, physics_dt_s=physics_dt_s, lidar=False
    )
    m, _ = compose.compile_model(cfg)
    return params_from_model(m, trailer, control_dt_s)
