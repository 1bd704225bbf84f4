"""The one parameter record of a composed vehicle-trailer system.

Every geometric or physical number that another package needs (the MPC, the planner, training)
comes from here, and ``system_params`` reads it from the compiled MJCF, so there is one source of
truth: the model files in ``assets/mjcf``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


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

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
