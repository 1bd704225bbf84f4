<!--
  Flight case (paper Sec. VI-A: 0.5 x 0.5 x 0.5 m) on four swivel castors, towed by a bar.
  Body frame "trailer": origin AT THE HITCH POINT (0.20 m above ground), x towards the vehicle,
  z up; the trailer extends along -x. Sources: README.md. SI units.
-->
<mujoco model="flight_case">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <!-- dry friction written into dof_frictionloss by twin.castors, proportional to each wheel's static
         load N: swivel bearing torque = swivel_friction_arm_m * N (mu_b 0.05 x r_b 30 mm swivel race), rolling
         resistance = rolling_resistance * N at the contact (hard castors on a hard floor). README.md -->
    <numeric name="swivel_friction_arm_m" data="0.0015"/>
    <numeric name="rolling_resistance" data="0.03"/>
  </custom>
  <default>
    <default class="flight_case">
      <default class="flight_case_visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="flight_case_collision">
        <geom contype="2" conaffinity="2" group="3" density="0" rgba="0.2 0.2 0.2 0.4"/>
      </default>
      <default class="flight_case_tyre">
        <geom type="sphere" size="0.04" contype="1" conaffinity="0" group="4" condim="3" priority="2"
              density="0" friction="0.8 0.005 0.0001" rgba="0.1 0.1 0.1 0.5"/>
      </default>
      <default class="flight_case_wheel_joint">
        <joint type="hinge" axis="0 1 0" damping="0.0005" armature="0.0003" solreffriction="0.004 1" solimpfriction="0.99 0.999 0.001 0.5 2"/>
      </default>
      <default class="flight_case_swivel_joint">
        <joint type="hinge" axis="0 0 1" damping="0.003" armature="0.001" solreffriction="0.004 1" solimpfriction="0.99 0.999 0.001 0.5 2"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="trailer" childclass="flight_case">
      <joint name="hitch_yaw" type="hinge" axis="0 0 1" range="-1.3 1.3" damping="0.02" armature="0.02"/>
      <joint name="hitch_pitch" type="hinge" axis="0 1 0" range="-0.35 0.35" damping="0.05" armature="0.02"/>
      <joint name="hitch_roll" type="hinge" axis="1 0 0" range="-0.35 0.35" damping="0.05" armature="0.02"/>
      <site name="imu" pos="0 0 0" size="0.015" rgba="1 0 1 1"/>
      <!-- case shell 0.5 x 0.5 x 0.42 m on 0.08 m castors (0.5 m overall), 11.2 kg incl. tow bar -->
      <inertial pos="-0.58 0 0.09" mass="11.2" diaginertia="0.40 0.42 0.47"/>
      <site name="centre" pos="-0.60 0 0.09" size="0.02"/>
      <site name="payload_mount" pos="-0.60 0 -0.10" size="0.02"/>
      <geom class="flight_case_visual" type="capsule" fromto="0 0 0 -0.35 0 0" size="0.012"/>
      <geom name="footprint" class="flight_case_collision" type="box" size="0.25 0.25 0.21" pos="-0.60 0 0.09"/>
      <geom class="flight_case_visual" type="box" size="0.25 0.25 0.21" pos="-0.60 0 0.09"/>
      <!-- four swivel castors: pivots 0.06 m inside the corners, 0.03 m trail, 0.04 m wheels -->
      <body name="castor_fl" pos="-0.41 0.19 -0.12">
        <inertial pos="-0.0150 0 -0.0200" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_fl" class="flight_case_swivel_joint"/>
        <geom class="flight_case_visual" type="capsule" fromto="0 0 0 -0.03 0 -0.04" size="0.005"/>
        <body name="castor_fl_wheel" pos="-0.03 0 -0.04">
          <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
          <joint name="castor_fl_wheel" class="flight_case_wheel_joint"/>
          <geom name="castor_fl_tyre" class="flight_case_tyre"/>
        </body>
      </body>
      <body name="castor_fr" pos="-0.41 -0.19 -0.12">
        <inertial pos="-0.0150 0 -0.0200" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_fr" class="flight_case_swivel_joint"/>
        <geom class="flight_case_visual" type="capsule" fromto="0 0 0 -0.03 0 -0.04" size="0.005"/>
        <body name="castor_fr_wheel" pos="-0.03 0 -0.04">
          <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
          <joint name="castor_fr_wheel" class="flight_case_wheel_joint"/>
          <geom name="castor_fr_tyre" class="flight_case_tyre"/>
        </body>
      </body>
      <body name="castor_rl" pos="-0.79 0.19 -0.12">
        <inertial pos="-0.0150 0 -0.0200" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_rl" class="flight_case_swivel_joint"/>
        <geom class="flight_case_visual" type="capsule" fromto="0 0 0 -0.03 0 -0.04" size="0.005"/>
        <body name="castor_rl_wheel" pos="-0.03 0 -0.04">
          <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
          <joint name="castor_rl_wheel" class="flight_case_wheel_joint"/>
          <geom name="castor_rl_tyre" class="flight_case_tyre"/>
        </body>
      </body>
      <body name="castor_rr" pos="-0.79 -0.19 -0.12">
        <inertial pos="-0.0150 0 -0.0200" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_rr" class="flight_case_swivel_joint"/>
        <geom class="flight_case_visual" type="capsule" fromto="0 0 0 -0.03 0 -0.04" size="0.005"/>
        <body name="castor_rr_wheel" pos="-0.03 0 -0.04">
          <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
          <joint name="castor_rr_wheel" class="flight_case_wheel_joint"/>
          <geom name="castor_rr_tyre" class="flight_case_tyre"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
