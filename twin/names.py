"""Every MJCF name the twin looks up, in one place (ids are resolved once, in twin.compose).

Parts are hand-written MJCF files in ``assets/mjcf``; composition attaches them with these prefixes.
An installed package carries them as package data (``twin/mjcf``, see :mod:`ttutil.resources`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ttutil.resources import data_dir

if TYPE_CHECKING:
    import mujoco

ASSETS_DIR: Path = data_dir("twin", "mjcf", "assets/mjcf", "hunter_se/hunter_se.xml")

VEHICLE_FILE = ASSETS_DIR / "hunter_se" / "hunter_se.xml"
PAYLOAD_FILE = ASSETS_DIR / "payload" / "barbell_plate.xml"
SCENE_FILES = {"flat": ASSETS_DIR / "scenes" / "flat.xml", "bumpy": ASSETS_DIR / "scenes" / "bumpy.xml"}


# attachment prefixes
VEHICLE = "hunter/"
TRAILER = "trailer/"
PAYLOAD = "payload/"
OBSTACLE = "obstacle/"
DYNAMIC = "dynamic/"

# scene
GROUND_GEOM = "ground"
HFIELD = "terrain"

# vehicle (prefixed with VEHICLE after attach)
BASE_BODY = VEHICLE + "base"
ROOT_JOINT = VEHICLE + "root"
CHASSIS_GEOM = VEHICLE + "chassis"
HITCH_SITE = VEHICLE + "hitch"
LIDAR_SITE = VEHICLE + "lidar"
STEER_JOINTS = (VEHICLE + "fl_steer", VEHICLE + "fr_steer")  # (left, right)
FRONT_WHEEL_BODIES = (VEHICLE + "fl_wheel", VEHICLE + "fr_wheel")
FRONT_STEER_BODIES = (VEHICLE + "fl_steer", VEHICLE + "fr_steer")  # knuckles: their pos sets wheelbase/track
REAR_WHEEL_BODIES = (VEHICLE + "rl_wheel", VEHICLE + "rr_wheel")
REAR_WHEEL_JOINTS = (VEHICLE + "rl_wheel", VEHICLE + "rr_wheel")
REAR_TYRE_GEOMS = (VEHICLE + "rl_tyre", VEHICLE + "rr_tyre")  # the driven tyres
TYRE_GEOM = VEHICLE + "rl_tyre"  # any tyre: its sphere radius is the wheel radius
STEER_ACTUATORS = (VEHICLE + "steer_fl", VEHICLE + "steer_fr")
DRIVE_P_ACTUATORS = (VEHICLE + "drive_rl_p", VEHICLE + "drive_rr_p")
DRIVE_I_ACTUATORS = (VEHICLE + "drive_rl_i", VEHICLE + "drive_rr_i")
NUM_MAX_STEER = VEHICLE + "max_steer_rad"
NUM_MAX_STEER_RATE = VEHICLE + "max_steer_rate_rad_s"
NUM_MAX_SPEED = VEHICLE + "max_speed_m_s"
NUM_MAX_ACCEL = VEHICLE + "max_accel_m_s2"
NUM_DRIVE_KI = VEHICLE + "drive_ki_nm_per_rad"
NUM_DRIVE_I_MAX = VEHICLE + "drive_i_max_nm"

# trailer (prefixed with TRAILER after attach)
TRAILER_BODY = TRAILER + "trailer"
TOW_BAR_BODY = TRAILER + "tow_bar"  # pinned at the hitch (yaw with stops + pitch); the trailer hangs on its far end
BAR_PITCH_JOINT = TRAILER + "bar_pitch"
HITCH_YAW_JOINT = TRAILER + "hitch_yaw"
HITCH_PITCH_JOINT = TRAILER + "hitch_pitch"
HITCH_ROLL_JOINT = TRAILER + "hitch_roll"
TRAILER_CENTRE_SITE = TRAILER + "centre"
TRAILER_AXLE_SITE = TRAILER + "axle"  # rigid-axle trailers only: midpoint of the fixed wheels
PAYLOAD_MOUNT_SITE = TRAILER + "payload_mount"
IMU_SITE = TRAILER + "imu"
TRAILER_FOOTPRINT_GEOM = TRAILER + "footprint"
SWIVEL_JOINT_PREFIX = "swivel_"  # castor swivel joints: swivel_fl, swivel_fr, ...
SKID_GEOM_PREFIX = "skid"  # sliding contact geoms of wheel-less trailers
NUM_SKID_FRICTION_SCALE = TRAILER + "skid_friction_scale"
SLIDE_PREFIX = "slide_"  # sliding feet (twin.slider): site slide_<foot>, actuators slide_<foot>_x/_y, geom skid_<foot>
NUM_SLIDE_STICTION_SPEED = TRAILER + "slide_stiction_speed_m_s"  # below it a sliding foot's friction is a damper
NUM_SWIVEL_FRICTION_ARM = TRAILER + "swivel_friction_arm_m"  # mu_b * r_b of a castor swivel bearing
NUM_ROLLING_RESISTANCE = TRAILER + "rolling_resistance"  # C_rr of the trailer wheels at the reference load
NUM_SWIVEL_PRELOAD = TRAILER + "swivel_torque_preload_nm"  # load-independent swivel torque (seals, preload)
NUM_ROLLING_EXPONENT = TRAILER + "rolling_resistance_exponent"  # F_rr ~ N^e
NUM_ROLLING_REF_LOAD = TRAILER + "rolling_reference_load_n"  # N_ref of C_rr and of the friction load law
NUM_FRICTION_LOAD_SENSITIVITY = TRAILER + "friction_load_sensitivity"  # mu(N) = mu (1 + p (N / N_ref - 1))
NUM_TYRE_CORNERING_FACTOR = TRAILER + "tyre_cornering_stiffness_factor"  # p_Ky1 of C_Fa(N) (twin.tyre)
NUM_TYRE_CORNERING_LOAD_FACTOR = TRAILER + "tyre_cornering_stiffness_load_factor"  # p_Ky2 of C_Fa(N)
RATED_PAYLOAD = "rated_payload_kg"  # <numeric> of every trailer MJCF: the heaviest payload it may carry
NUM_TYRE_VERTICAL_STIFFNESS = TRAILER + "tyre_vertical_stiffness_n_m"  # trailer tyres' radial stiffness (twin.supports)
NUM_TYRE_VERTICAL_DAMPING = TRAILER + "tyre_vertical_damping_n_s_m"  # ... and damping

# payload
PLATE_BODY = PAYLOAD + "plate"
PLATE_GEOM = PAYLOAD + "plate"

# geom groups (also the LiDAR's geomgroup mask)
GROUP_GROUND = 0
GROUP_OBSTACLE = 1
GROUP_ROBOT_VISUAL = 2
GROUP_ROBOT_COLLISION = 3
GROUP_ROBOT_GROUND_CONTACT = 4

# contype / conaffinity bits
BIT_GROUND = 1
BIT_BODY = 2


def numeric(m: mujoco.MjModel, name: str, default: float | None = None) -> float:
    """The model's ``<numeric name=...>`` value; ``default`` where the model has none (None: a KeyError)."""
    try:
        return float(m.numeric(name).data[0])
    except KeyError:
        if default is None:
            raise
        return default
