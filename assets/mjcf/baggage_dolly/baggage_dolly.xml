<!--
  Airport baggage dolly: 2.0 x 1.2 m deck on a 1.15 m tow bar, two front swivel castors with trail,
  two rear rigid wheels 3.0 m behind the hitch (the longest train that ships). Same layout rules as
  the luggage cart (docs/adding-a-trailer.md). Body frames "tow_bar" and "trailer": origin AT THE
  HITCH POINT (0.20 m above ground), x along the tow bar towards the vehicle, z up. The dolly extends
  along -x. Sources and estimates: README.md. SI units.
-->
<mujoco model="baggage_dolly">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <!-- rated payload (kg), its source in README.md; twin.config refuses a heavier payload -->
    <numeric name="rated_payload_kg" data="200"/>
    <!-- wheel friction laws of twin/castors.py (README.md), evaluated from each tyre's actual contact load N:
         swivel torque = swivel_torque_preload_nm + swivel_friction_arm_m * N; rolling force =
         rolling_resistance * N * (N / rolling_reference_load_n)^(rolling_resistance_exponent - 1);
         tyre friction = floor mu * (1 + friction_load_sensitivity * (N / rolling_reference_load_n - 1)) -->
    <numeric name="swivel_torque_preload_nm" data="0.05"/>
    <numeric name="swivel_friction_arm_m" data="0.0025"/>
    <numeric name="rolling_resistance" data="0.013"/>
    <numeric name="rolling_resistance_exponent" data="1.3333"/>
    <numeric name="rolling_reference_load_n" data="100"/>
    <numeric name="friction_load_sensitivity" data="-0.1"/>
    <!-- castor tyres (twin/tyre.py): cornering stiffness C_Fa(N) = p_Ky1 N_ref sin(2 atan(N / (p_Ky2 N_ref))) -->
    <numeric name="tyre_cornering_stiffness_factor" data="30"/>
    <numeric name="tyre_cornering_stiffness_load_factor" data="1.7"/>
    <!-- tyre vertical (radial) stiffness and damping of every wheel, castor or fixed (twin/supports.py; README.md
         "Tyre vertical stiffness"): 200 mm solid-rubber castor / fixed wheel -->
    <numeric name="tyre_vertical_stiffness_n_m" data="350000"/>
    <numeric name="tyre_vertical_damping_n_s_m" data="4000"/>
  </custom>
  <default>
    <default class="dolly">
      <default class="dolly_visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.85 0.55 0.1 1"/>
      </default>
      <default class="dolly_collision">
        <geom contype="2" conaffinity="2" group="3" density="0" rgba="0.5 0.5 0.7 0.4"/>
      </default>
      <default class="dolly_tyre">
        <!-- solref: the friction rows' time constant (2 steps); the normal row's solref is written from the
             stiffness numerics with this constant impedance (twin/supports.py) -->
        <geom type="sphere" size="0.10" contype="1" conaffinity="0" group="4" condim="3" priority="2"
              solref="0.008 1" solimp="0.75 0.75 0.001 0.5 2" density="0" friction="0.8 0.005 0.0001" rgba="0.1 0.1 0.1 0.5"/>
      </default>
      <default class="dolly_wheel_joint">
        <joint type="hinge" axis="0 1 0" damping="0.0005" armature="0.002" solreffriction="0.008 1" solimpfriction="0.995 0.999 0.001 0.5 2"/>
      </default>
      <default class="dolly_tyre_lateral">
        <!-- tyre lateral carcass: stiffness C_Fy (N/m), carcass damping (N s/m); armature: see twin/tyre.py -->
        <joint type="slide" axis="0 1 0" stiffness="80000" damping="100" armature="3"/>
      </default>
      <default class="dolly_tyre_yaw">
        <joint type="hinge" axis="0 0 1"/>
      </default>
      <default class="dolly_swivel_joint">
        <joint type="hinge" axis="0 0 1" damping="0.01" armature="0" solreffriction="0.008 1" solimpfriction="0.995 0.999 0.001 0.5 2"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="tow_bar" childclass="dolly">
      <!-- tow bar (1.15 m, 3.0 kg steel tube, its own body): pinned at the vehicle's hitch by the yaw joint with
           the mechanical stops and a free pitch joint, and at the dolly's clevis by pitch + roll, so the dolly
           stands on its own wheels and the hitch carries half the bar's weight (docs/adding-a-trailer.md) -->
      <joint name="hitch_yaw" type="hinge" axis="0 0 1" range="-1.3 1.3" damping="0.02" armature="0.02"/>
      <joint name="bar_pitch" type="hinge" axis="0 1 0" range="-0.5 0.5" damping="0.01"/>
      <!-- uniform bar: CoM at its middle, I = m L^2 / 12 = 3.0 x 1.3225 / 12 = 0.331 about y and z -->
      <inertial pos="-0.575 0 0" mass="3.0" diaginertia="0.001 0.331 0.331"/>
      <geom class="dolly_visual" type="capsule" fromto="0 0 0 -1.15 0 0" size="0.02"/>
      <!-- dolly body frame: origin at the hitch point with the bar straight (every position below is "from the
           hitch", as l_hr is), rotating about the clevis pin at (-1.15, 0, 0) -->
      <body name="trailer">
      <joint name="hitch_pitch" type="hinge" pos="-1.15 0 0" axis="0 1 0" range="-0.35 0.35" damping="0.05"/>
      <joint name="hitch_roll" type="hinge" pos="-1.15 0 0" axis="1 0 0" range="-0.35 0.35" damping="0.05"/>
      <!-- deck: 49 kg steel frame with a plank floor, 2.0 x 1.2 x 0.04 m (box inertia about its centre:
           m (b^2 + c^2) / 12 = 5.886, m (a^2 + c^2) / 12 = 16.34, m (a^2 + b^2) / 12 = 22.21) -->
      <inertial pos="-2.15 0 0.02" mass="49.0" diaginertia="5.886 16.34 22.21"/>
      <site name="imu" pos="0 0 0" size="0.015" rgba="1 0 1 1"/>
      <!-- trailer reference point x_r: footprint centre, l_hr = 1.15 + 2.0 / 2 = 2.15 m behind the hitch -->
      <site name="centre" pos="-2.15 0 0.02" size="0.02"/>
      <site name="payload_mount" pos="-2.15 0 0.04" size="0.02"/>
      <!-- footprint / collision: the deck, 0.20 m to 0.24 m above ground, centred on site "centre" -->
      <geom name="footprint" class="dolly_collision" type="box" size="1.00 0.60 0.02" pos="-2.15 0 0.02"/>
      <geom class="dolly_visual" type="box" size="1.00 0.60 0.02" pos="-2.15 0 0.02"/>

      <!-- front swivel castors: pivot under the deck 0.15 m inside its front corners, 0.06 m trail,
           0.10 m wheel (200 mm) -->
      <body name="castor_fl" pos="-1.30 0.45 0.0">
        <inertial pos="-0.03 0 -0.05" mass="1.0" diaginertia="0.003 0.003 0.0015"/>
        <joint name="swivel_fl" class="dolly_swivel_joint"/>
        <geom class="dolly_visual" type="capsule" fromto="0 0 0 -0.06 0 -0.10" size="0.01"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_fl_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_fl_tread" pos="-0.06 0 -0.10">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_fl_tyre_lateral" class="dolly_tyre_lateral"/>
          <joint name="castor_fl_tyre_yaw" class="dolly_tyre_yaw"/>
          <body name="castor_fl_wheel">
            <!-- 1.5 kg wheel, 200 x 50 mm: spin m r^2 / 2 = 0.0075, about a diameter m r^2 / 4 = 0.00375 -->
            <inertial pos="0 0 0" mass="1.5" diaginertia="0.00375 0.0075 0.00375"/>
            <joint name="castor_fl_wheel" class="dolly_wheel_joint"/>
            <geom name="castor_fl_tyre" class="dolly_tyre"/>
          </body>
        </body>
      </body>
      <body name="castor_fr" pos="-1.30 -0.45 0.0">
        <inertial pos="-0.03 0 -0.05" mass="1.0" diaginertia="0.003 0.003 0.0015"/>
        <joint name="swivel_fr" class="dolly_swivel_joint"/>
        <geom class="dolly_visual" type="capsule" fromto="0 0 0 -0.06 0 -0.10" size="0.01"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_fr_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_fr_tread" pos="-0.06 0 -0.10">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_fr_tyre_lateral" class="dolly_tyre_lateral"/>
          <joint name="castor_fr_tyre_yaw" class="dolly_tyre_yaw"/>
          <body name="castor_fr_wheel">
            <inertial pos="0 0 0" mass="1.5" diaginertia="0.00375 0.0075 0.00375"/>
            <joint name="castor_fr_wheel" class="dolly_wheel_joint"/>
            <geom name="castor_fr_tyre" class="dolly_tyre"/>
          </body>
        </body>
      </body>
      <!-- rear rigid wheels: fixed to the deck, 0.15 m inside the rear corners; site "axle": their
           midpoint, the point the dolly pivots about (twin.params l_axle_m = 3.00 m) -->
      <site name="axle" pos="-3.00 0 -0.10" size="0.02"/>
      <body name="rigid_rl_wheel" pos="-3.00 0.45 -0.10">
        <inertial pos="0 0 0" mass="1.5" diaginertia="0.00375 0.0075 0.00375"/>
        <joint name="rigid_rl_wheel" class="dolly_wheel_joint"/>
        <geom name="rigid_rl_tyre" class="dolly_tyre"/>
      </body>
      <body name="rigid_rr_wheel" pos="-3.00 -0.45 -0.10">
        <inertial pos="0 0 0" mass="1.5" diaginertia="0.00375 0.0075 0.00375"/>
        <joint name="rigid_rr_wheel" class="dolly_wheel_joint"/>
        <geom name="rigid_rr_tyre" class="dolly_tyre"/>
      </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <!-- straight-tangent tyres (twin/tyre.py): psi = c v_1, c written at run time -->
    <joint name="castor_fl_tyre_tilt" joint1="castor_fl_tyre_yaw" joint2="castor_fl_tyre_lateral" polycoef="0 0 0 0 0"/>
    <joint name="castor_fr_tyre_tilt" joint1="castor_fr_tyre_yaw" joint2="castor_fr_tyre_lateral" polycoef="0 0 0 0 0"/>
  </equality>
</mujoco>
