<!--
  Suitcase (paper Sec. VI-A: 0.45 x 0.28 x 0.73 m) on four small spinner castors, towed by a bar.
  Body frame "trailer": origin AT THE HITCH POINT (0.20 m above ground), x towards the vehicle,
  z up; the trailer extends along -x. Sources: README.md. SI units.
-->
<mujoco model="suitcase">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <!-- rated payload (kg), its source in README.md; twin.config refuses a heavier payload -->
    <numeric name="rated_payload_kg" data="60"/>
    <!-- wheel friction laws of twin/castors.py (README.md "Castor and tyre laws"), evaluated from each tyre's actual
         contact load N (refreshed every control step):
         swivel torque = swivel_torque_preload_nm + swivel_friction_arm_m * N (seals/preload + mu_b r_b N);
         rolling force = rolling_resistance * N * (N / rolling_reference_load_n)^(rolling_resistance_exponent - 1);
         tyre friction = floor mu * (1 + friction_load_sensitivity * (N / rolling_reference_load_n - 1)) -->
    <numeric name="swivel_torque_preload_nm" data="0.005"/>
    <numeric name="swivel_friction_arm_m" data="0.00075"/>
    <numeric name="rolling_resistance" data="0.02"/>
    <numeric name="rolling_resistance_exponent" data="1.3333"/>
    <numeric name="rolling_reference_load_n" data="100"/>
    <numeric name="friction_load_sensitivity" data="-0.1"/>
    <!-- castor tyres (twin/tyre.py): cornering stiffness C_Fa(N) = p_Ky1 N_ref sin(2 atan(N / (p_Ky2 N_ref))) -->
    <numeric name="tyre_cornering_stiffness_factor" data="7.5"/>
    <numeric name="tyre_cornering_stiffness_load_factor" data="1.7"/>
    <!-- tyre vertical (radial) stiffness and damping of every wheel, castor or fixed (twin/supports.py; README.md
         "Tyre vertical stiffness"): 50 mm spinner -->
    <numeric name="tyre_vertical_stiffness_n_m" data="200000"/>
    <numeric name="tyre_vertical_damping_n_s_m" data="1000"/>
  </custom>
  <default>
    <default class="suitcase">
      <default class="suitcase_visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.6 0.1 0.1 1"/>
      </default>
      <default class="suitcase_collision">
        <geom contype="2" conaffinity="2" group="3" density="0" rgba="0.6 0.1 0.1 0.4"/>
      </default>
      <default class="suitcase_tyre">
        <!-- solref: the friction rows' time constant (2 steps); the normal row's solref is written from the
             stiffness numerics with this constant impedance (twin/supports.py) -->
        <geom type="sphere" size="0.025" contype="1" conaffinity="0" group="4" condim="3" priority="2"
              solref="0.008 1" solimp="0.75 0.75 0.001 0.5 2" density="0" friction="0.8 0.005 0.0001" rgba="0.1 0.1 0.1 0.5"/>
      </default>
      <default class="suitcase_wheel_joint">
        <joint type="hinge" axis="0 1 0" damping="0.0005" armature="0.0003" solreffriction="0.008 1" solimpfriction="0.995 0.999 0.001 0.5 2"/>
      </default>
      <default class="suitcase_tyre_lateral">
        <!-- tyre lateral carcass: stiffness C_Fy (N/m), carcass damping (N s/m); armature: see twin/tyre.py -->
        <joint type="slide" axis="0 1 0" stiffness="80000" damping="100" armature="3"/>
      </default>
      <default class="suitcase_tyre_yaw">
        <joint type="hinge" axis="0 0 1"/>
      </default>
      <default class="suitcase_swivel_joint">
        <joint type="hinge" axis="0 0 1" damping="0.003" armature="0" solreffriction="0.008 1" solimpfriction="0.995 0.999 0.001 0.5 2"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="tow_bar" childclass="suitcase">
      <!-- tow bar (0.3 m, 0.4 kg, its own body): pinned at the vehicle's hitch by the yaw joint with the
           mechanical stops and a free pitch joint (the bar lifts and drops with the trailer), and at the
           trailer's clevis by pitch + roll. So the trailer stands on its own wheels/feet and the hitch carries
           the bar's weight share (0.2 kg: uniform bar), see docs/adding-a-trailer.md -->
      <joint name="hitch_yaw" type="hinge" axis="0 0 1" range="-1.3 1.3" damping="0.02" armature="0.02"/>
      <joint name="bar_pitch" type="hinge" axis="0 1 0" range="-0.5 0.5" damping="0.01"/>
      <inertial pos="-0.15 0 0" mass="0.4" diaginertia="0.0001 0.003 0.003"/>
      <geom class="suitcase_visual" type="capsule" fromto="0 0 0 -0.3 0 0" size="0.01"/>
      <!-- trailer body frame: origin at the hitch point with the bar straight (so every position below is
           "from the hitch", as l_hr is), rotating about the clevis pin at (-0.3, 0, 0) -->
      <body name="trailer">
      <joint name="hitch_pitch" type="hinge" pos="-0.3 0 0" axis="0 1 0" range="-0.35 0.35" damping="0.05"/>
      <joint name="hitch_roll" type="hinge" pos="-0.3 0 0" axis="1 0 0" range="-0.35 0.35" damping="0.05"/>
      <!-- shell 0.45 (along the tow direction) x 0.28 x 0.67 m on 0.06 m spinners (0.73 m overall), 3.7 kg -->
      <inertial pos="-0.525 0 0.195" mass="3.7" diaginertia="0.17 0.19 0.09"/>
      <site name="imu" pos="0 0 0" size="0.015" rgba="1 0 1 1"/>
      <site name="centre" pos="-0.525 0 0.195" size="0.02"/>
      <site name="payload_mount" pos="-0.525 0 -0.12" size="0.02"/>
      <geom name="footprint" class="suitcase_collision" type="box" size="0.225 0.14 0.335" pos="-0.525 0 0.195"/>
      <geom class="suitcase_visual" type="box" size="0.225 0.14 0.335" pos="-0.525 0 0.195"/>
      <!-- four spinner castors: pivots 0.04 m inside the corners, 0.015 m trail, 0.025 m wheels -->
      <body name="castor_fl" pos="-0.34 0.1 -0.14">
        <inertial pos="-0.0075 0 -0.0175" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_fl" class="suitcase_swivel_joint"/>
        <geom class="suitcase_visual" type="capsule" fromto="0 0 0 -0.015 0 -0.035" size="0.005"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_fl_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_fl_tread" pos="-0.015 0 -0.035">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_fl_tyre_lateral" class="suitcase_tyre_lateral"/>
          <joint name="castor_fl_tyre_yaw" class="suitcase_tyre_yaw"/>
          <body name="castor_fl_wheel">
            <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
            <joint name="castor_fl_wheel" class="suitcase_wheel_joint"/>
            <geom name="castor_fl_tyre" class="suitcase_tyre"/>
          </body>
        </body>
      </body>
      <body name="castor_fr" pos="-0.34 -0.1 -0.14">
        <inertial pos="-0.0075 0 -0.0175" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_fr" class="suitcase_swivel_joint"/>
        <geom class="suitcase_visual" type="capsule" fromto="0 0 0 -0.015 0 -0.035" size="0.005"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_fr_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_fr_tread" pos="-0.015 0 -0.035">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_fr_tyre_lateral" class="suitcase_tyre_lateral"/>
          <joint name="castor_fr_tyre_yaw" class="suitcase_tyre_yaw"/>
          <body name="castor_fr_wheel">
            <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
            <joint name="castor_fr_wheel" class="suitcase_wheel_joint"/>
            <geom name="castor_fr_tyre" class="suitcase_tyre"/>
          </body>
        </body>
      </body>
      <body name="castor_rl" pos="-0.71 0.1 -0.14">
        <inertial pos="-0.0075 0 -0.0175" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_rl" class="suitcase_swivel_joint"/>
        <geom class="suitcase_visual" type="capsule" fromto="0 0 0 -0.015 0 -0.035" size="0.005"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_rl_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_rl_tread" pos="-0.015 0 -0.035">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_rl_tyre_lateral" class="suitcase_tyre_lateral"/>
          <joint name="castor_rl_tyre_yaw" class="suitcase_tyre_yaw"/>
          <body name="castor_rl_wheel">
            <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
            <joint name="castor_rl_wheel" class="suitcase_wheel_joint"/>
            <geom name="castor_rl_tyre" class="suitcase_tyre"/>
          </body>
        </body>
      </body>
      <body name="castor_rr" pos="-0.71 -0.1 -0.14">
        <inertial pos="-0.0075 0 -0.0175" mass="0.1" diaginertia="0.00008 0.00008 0.00004"/>
        <joint name="swivel_rr" class="suitcase_swivel_joint"/>
        <geom class="suitcase_visual" type="capsule" fromto="0 0 0 -0.015 0 -0.035" size="0.005"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_rr_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_rr_tread" pos="-0.015 0 -0.035">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_rr_tyre_lateral" class="suitcase_tyre_lateral"/>
          <joint name="castor_rr_tyre_yaw" class="suitcase_tyre_yaw"/>
          <body name="castor_rr_wheel">
            <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00006 0.00004"/>
            <joint name="castor_rr_wheel" class="suitcase_wheel_joint"/>
            <geom name="castor_rr_tyre" class="suitcase_tyre"/>
          </body>
        </body>
      </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <!-- straight-tangent tyres (twin/tyre.py): psi = c v_1, c written at run time -->
    <joint name="castor_fl_tyre_tilt" joint1="castor_fl_tyre_yaw" joint2="castor_fl_tyre_lateral" polycoef="0 0 0 0 0"/>
    <joint name="castor_fr_tyre_tilt" joint1="castor_fr_tyre_yaw" joint2="castor_fr_tyre_lateral" polycoef="0 0 0 0 0"/>
    <joint name="castor_rl_tyre_tilt" joint1="castor_rl_tyre_yaw" joint2="castor_rl_tyre_lateral" polycoef="0 0 0 0 0"/>
    <joint name="castor_rr_tyre_tilt" joint1="castor_rr_tyre_yaw" joint2="castor_rr_tyre_lateral" polycoef="0 0 0 0 0"/>
  </equality>
</mujoco>
