<!--
  Platform trolley (paper Sec. VI-A: 0.9 x 0.6 x 0.2 m): two front swivel castors with trail,
  two rear rigid wheels, tow bar to the vehicle hitch.
  Body frame "trailer": origin AT THE HITCH POINT (0.20 m above ground), x along the tow bar
  towards the vehicle, z up. The trailer extends along -x. Sources: README.md. SI units.
-->
<mujoco model="platform_trolley">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <!-- rated payload (kg), its source in README.md; twin.config refuses a heavier payload -->
    <numeric name="rated_payload_kg" data="150"/>
    <!-- wheel friction laws of twin/castors.py (README.md "Castor and tyre laws"), evaluated from each tyre's actual
         contact load N (refreshed every control step):
         swivel torque = swivel_torque_preload_nm + swivel_friction_arm_m * N (seals/preload + mu_b r_b N);
         rolling force = rolling_resistance * N * (N / rolling_reference_load_n)^(rolling_resistance_exponent - 1);
         tyre friction = floor mu * (1 + friction_load_sensitivity * (N / rolling_reference_load_n - 1)) -->
    <numeric name="swivel_torque_preload_nm" data="0.02"/>
    <numeric name="swivel_friction_arm_m" data="0.0015"/>
    <numeric name="rolling_resistance" data="0.02"/>
    <numeric name="rolling_resistance_exponent" data="1.3333"/>
    <numeric name="rolling_reference_load_n" data="100"/>
    <numeric name="friction_load_sensitivity" data="-0.1"/>
    <!-- castor tyres (twin/tyre.py): cornering stiffness C_Fa(N) = p_Ky1 N_ref sin(2 atan(N / (p_Ky2 N_ref))) -->
    <numeric name="tyre_cornering_stiffness_factor" data="15"/>
    <numeric name="tyre_cornering_stiffness_load_factor" data="1.7"/>
    <!-- tyre vertical (radial) stiffness and damping of every wheel, castor or fixed (twin/supports.py; README.md
         "Tyre vertical stiffness"): 100 mm rubber-tread castor / fixed wheel -->
    <numeric name="tyre_vertical_stiffness_n_m" data="250000"/>
    <numeric name="tyre_vertical_damping_n_s_m" data="1000"/>
  </custom>
  <default>
    <default class="trolley">
      <default class="trolley_visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.3 0.4 0.7 1"/>
      </default>
      <default class="trolley_collision">
        <geom contype="2" conaffinity="2" group="3" density="0" rgba="0.3 0.4 0.9 0.4"/>
      </default>
      <default class="trolley_tyre">
        <!-- solref: the friction rows' time constant (2 steps); the normal row's solref is written from the
             stiffness numerics with this constant impedance (twin/supports.py) -->
        <geom type="sphere" size="0.05" contype="1" conaffinity="0" group="4" condim="3" priority="2"
              solref="0.008 1" solimp="0.75 0.75 0.001 0.5 2" density="0" friction="0.8 0.005 0.0001" rgba="0.1 0.1 0.1 0.5"/>
      </default>
      <default class="trolley_wheel_joint">
        <joint type="hinge" axis="0 1 0" damping="0.0005" armature="0.002" solreffriction="0.008 1" solimpfriction="0.995 0.999 0.001 0.5 2"/>
      </default>
      <default class="trolley_tyre_lateral">
        <!-- tyre lateral carcass: stiffness C_Fy (N/m), carcass damping (N s/m); armature: see twin/tyre.py -->
        <joint type="slide" axis="0 1 0" stiffness="80000" damping="100" armature="3"/>
      </default>
      <default class="trolley_tyre_yaw">
        <joint type="hinge" axis="0 0 1"/>
      </default>
      <default class="trolley_swivel_joint">
        <joint type="hinge" axis="0 0 1" damping="0.005" armature="0" solreffriction="0.008 1" solimpfriction="0.995 0.999 0.001 0.5 2"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="tow_bar" childclass="trolley">
      <!-- tow bar (0.4 m, 1.0 kg, its own body): pinned at the vehicle's hitch by the yaw joint with the
           mechanical stops and a free pitch joint (the bar lifts and drops with the trailer), and at the
           trailer's clevis by pitch + roll. So the trailer stands on its own wheels/feet and the hitch carries
           the bar's weight share (0.5 kg: uniform bar), see docs/adding-a-trailer.md -->
      <joint name="hitch_yaw" type="hinge" axis="0 0 1" range="-1.3 1.3" damping="0.02" armature="0.02"/>
      <joint name="bar_pitch" type="hinge" axis="0 1 0" range="-0.5 0.5" damping="0.01"/>
      <inertial pos="-0.2 0 0" mass="1.0" diaginertia="0.0001 0.01333 0.01333"/>
      <geom class="trolley_visual" type="capsule" fromto="0 0 0 -0.4 0 0" size="0.012"/>
      <!-- trailer body frame: origin at the hitch point with the bar straight (so every position below is
           "from the hitch", as l_hr is), rotating about the clevis pin at (-0.4, 0, 0) -->
      <body name="trailer">
      <joint name="hitch_pitch" type="hinge" pos="-0.4 0 0" axis="0 1 0" range="-0.35 0.35" damping="0.05"/>
      <joint name="hitch_roll" type="hinge" pos="-0.4 0 0" axis="1 0 0" range="-0.35 0.35" damping="0.05"/>
      <!-- deck 8 kg steel/plywood platform 0.9 x 0.6 x 0.04 m (box inertia) -->
      <inertial pos="-0.85 0 -0.02" mass="8.0" diaginertia="0.241 0.541 0.78"/>
      <site name="imu" pos="0 0 0" size="0.015" rgba="1 0 1 1"/>
      <!-- trailer reference point x_r: footprint centre, l_hr = 0.85 m behind the hitch -->
      <site name="centre" pos="-0.85 0 -0.02" size="0.02"/>
      <site name="payload_mount" pos="-0.85 0 0.0" size="0.02"/>
      <!-- footprint / collision: the deck, 0.16 m to 0.20 m above ground -->
      <geom name="footprint" class="trolley_collision" type="box" size="0.45 0.30 0.02" pos="-0.85 0 -0.02"/>
      <geom class="trolley_visual" type="box" size="0.45 0.30 0.02" pos="-0.85 0 -0.02"/>

      <!-- front swivel castors: pivot 0.08 m inside the deck corners, 0.035 m trail, 0.05 m wheel -->
      <body name="castor_fl" pos="-0.48 0.22 -0.04">
        <inertial pos="-0.015 0 -0.05" mass="0.15" diaginertia="0.0002 0.0002 0.0001"/>
        <joint name="swivel_fl" class="trolley_swivel_joint"/>
        <geom class="trolley_visual" type="capsule" fromto="0 0 0 -0.035 0 -0.06" size="0.006"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_fl_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_fl_tread" pos="-0.035 0 -0.11">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_fl_tyre_lateral" class="trolley_tyre_lateral"/>
          <joint name="castor_fl_tyre_yaw" class="trolley_tyre_yaw"/>
          <body name="castor_fl_wheel">
            <inertial pos="0 0 0" mass="0.2" diaginertia="0.00015 0.00025 0.00015"/>
            <joint name="castor_fl_wheel" class="trolley_wheel_joint"/>
            <geom name="castor_fl_tyre" class="trolley_tyre"/>
          </body>
        </body>
      </body>
      <body name="castor_fr" pos="-0.48 -0.22 -0.04">
        <inertial pos="-0.015 0 -0.05" mass="0.15" diaginertia="0.0002 0.0002 0.0001"/>
        <joint name="swivel_fr" class="trolley_swivel_joint"/>
        <geom class="trolley_visual" type="capsule" fromto="0 0 0 -0.035 0 -0.06" size="0.006"/>
        <!-- tyre tread (twin/tyre.py): lateral deflection v_1 (carcass spring) and contact-line angle psi,
             tied by the equality castor_fr_tyre_tilt; the wheel below keeps its frictional contact -->
        <body name="castor_fr_tread" pos="-0.035 0 -0.11">
          <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
          <joint name="castor_fr_tyre_lateral" class="trolley_tyre_lateral"/>
          <joint name="castor_fr_tyre_yaw" class="trolley_tyre_yaw"/>
          <body name="castor_fr_wheel">
            <inertial pos="0 0 0" mass="0.2" diaginertia="0.00015 0.00025 0.00015"/>
            <joint name="castor_fr_wheel" class="trolley_wheel_joint"/>
            <geom name="castor_fr_tyre" class="trolley_tyre"/>
          </body>
        </body>
      </body>
      <!-- rear rigid wheels: fixed to the deck, 0.08 m inside the rear corners; site "axle": their
           midpoint, the point the trolley pivots about (twin.params l_axle_m) -->
      <site name="axle" pos="-1.22 0 -0.15" size="0.02"/>
      <body name="rigid_rl_wheel" pos="-1.22 0.22 -0.15">
        <inertial pos="0 0 0" mass="0.2" diaginertia="0.00015 0.00025 0.00015"/>
        <joint name="rigid_rl_wheel" class="trolley_wheel_joint"/>
        <geom name="rigid_rl_tyre" class="trolley_tyre"/>
      </body>
      <body name="rigid_rr_wheel" pos="-1.22 -0.22 -0.15">
        <inertial pos="0 0 0" mass="0.2" diaginertia="0.00015 0.00025 0.00015"/>
        <joint name="rigid_rr_wheel" class="trolley_wheel_joint"/>
        <geom name="rigid_rr_tyre" class="trolley_tyre"/>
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
