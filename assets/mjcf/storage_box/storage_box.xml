<!--
  Plastic storage box (paper Sec. VI-A: 0.65 x 0.50 x 0.42 m), no wheels: it slides on its base.
  Body frame "trailer": origin AT THE HITCH POINT (0.20 m above ground), x towards the vehicle,
  z up; the box extends along -x. Sources: README.md. SI units.
-->
<mujoco model="storage_box">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <!-- rated payload (kg), its source in README.md; twin.config refuses a heavier payload -->
    <numeric name="rated_payload_kg" data="60"/>
    <!-- polypropylene on floor slides with ~0.45 x the tyre/floor friction coefficient (README) -->
    <numeric name="skid_friction_scale" data="0.45"/>
    <!-- sliding feet (twin/slider.py): below this speed a foot's friction is a stiff damper (stiction, README) -->
    <numeric name="slide_stiction_speed_m_s" data="0.005"/>
  </custom>
  <default>
    <default class="storage_box">
      <default class="storage_box_visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.2 0.5 0.8 0.8"/>
      </default>
      <default class="storage_box_collision">
        <geom contype="2" conaffinity="2" group="3" density="0" rgba="0.2 0.5 0.8 0.4"/>
      </default>
      <default class="storage_box_skid">
        <!-- condim 1: the contact gives the normal force only; the dry friction is the feet's slide_* actuators
             (twin/slider.py: isotropic Coulomb friction from each foot's contact normal force). The friction
             coefficient stays here: the twin writes floor friction x skid_friction_scale into it -->
        <geom type="sphere" size="0.02" contype="1" conaffinity="0" group="4" condim="1" priority="2" density="0"
              friction="0.36 0.005 0.0001" rgba="0.1 0.3 0.6 0.5"/>
      </default>
      <default class="storage_box_slide">
        <!-- a foot's friction force along one axis of its slide_* site: F = -c v (biasprm[2] = -c, force range
             +-limit), c and the limit refreshed from the contact normal force by twin/slider.py -->
        <general biastype="affine" biasprm="0 0 0" gainprm="0" forcelimited="true" forcerange="-1e-9 1e-9"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="tow_bar" childclass="storage_box">
      <!-- tow bar (0.35 m, 0.5 kg, its own body): pinned at the vehicle's hitch by the yaw joint with the
           mechanical stops and a free pitch joint (the bar lifts and drops with the trailer), and at the
           trailer's clevis by pitch + roll. So the trailer stands on its own wheels/feet and the hitch carries
           the bar's weight share (0.25 kg: uniform bar), see docs/adding-a-trailer.md -->
      <joint name="hitch_yaw" type="hinge" axis="0 0 1" range="-1.3 1.3" damping="0.02" armature="0.02"/>
      <joint name="bar_pitch" type="hinge" axis="0 1 0" range="-0.5 0.5" damping="0.01"/>
      <inertial pos="-0.175 0 0" mass="0.5" diaginertia="0.0001 0.005104 0.005104"/>
      <geom class="storage_box_visual" type="capsule" fromto="0 0 0 -0.35 0 0" size="0.01"/>
      <!-- trailer body frame: origin at the hitch point with the bar straight (so every position below is
           "from the hitch", as l_hr is), rotating about the clevis pin at (-0.35, 0, 0) -->
      <body name="trailer">
      <joint name="hitch_pitch" type="hinge" pos="-0.35 0 0" axis="0 1 0" range="-0.35 0.35" damping="0.05"/>
      <joint name="hitch_roll" type="hinge" pos="-0.35 0 0" axis="1 0 0" range="-0.35 0.35" damping="0.05"/>
      <!-- 2.5 kg polypropylene box; hollow-box inertia (about 1.5 x the solid box) -->
      <inertial pos="-0.675 0 0.0" mass="2.5" diaginertia="0.12 0.16 0.19"/>
      <site name="imu" pos="0 0 0" size="0.015" rgba="1 0 1 1"/>
      <site name="centre" pos="-0.675 0 0.01" size="0.02"/>
      <site name="payload_mount" pos="-0.675 0 -0.18" size="0.02"/>
      <geom name="footprint" class="storage_box_collision" type="box" size="0.325 0.25 0.21" pos="-0.675 0 0.01"/>
      <geom class="storage_box_visual" type="box" size="0.325 0.25 0.21" pos="-0.675 0 0.01"/>
      <!-- the sliding base: four moulded feet (2 cm spheres) 3 cm inside the corners of the base -->
      <geom name="skid_fl" class="storage_box_skid" pos="-0.38 0.19 -0.18"/>
      <geom name="skid_fr" class="storage_box_skid" pos="-0.38 -0.19 -0.18"/>
      <geom name="skid_rl" class="storage_box_skid" pos="-0.97 0.19 -0.18"/>
      <geom name="skid_rr" class="storage_box_skid" pos="-0.97 -0.19 -0.18"/>
      <!-- each foot's contact point (the sphere's lowest point, on the floor): the friction acts there, along
           the box's x and y axes (declared sliding by the slide_<foot>_x / _y actuators below) -->
      <site name="slide_fl" pos="-0.38 0.19 -0.2" size="0.005"/>
      <site name="slide_fr" pos="-0.38 -0.19 -0.2" size="0.005"/>
      <site name="slide_rl" pos="-0.97 0.19 -0.2" size="0.005"/>
      <site name="slide_rr" pos="-0.97 -0.19 -0.2" size="0.005"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="slide_fl_x" class="storage_box_slide" site="slide_fl" gear="1 0 0 0 0 0"/>
    <general name="slide_fl_y" class="storage_box_slide" site="slide_fl" gear="0 1 0 0 0 0"/>
    <general name="slide_fr_x" class="storage_box_slide" site="slide_fr" gear="1 0 0 0 0 0"/>
    <general name="slide_fr_y" class="storage_box_slide" site="slide_fr" gear="0 1 0 0 0 0"/>
    <general name="slide_rl_x" class="storage_box_slide" site="slide_rl" gear="1 0 0 0 0 0"/>
    <general name="slide_rl_y" class="storage_box_slide" site="slide_rl" gear="0 1 0 0 0 0"/>
    <general name="slide_rr_x" class="storage_box_slide" site="slide_rr" gear="1 0 0 0 0 0"/>
    <general name="slide_rr_y" class="storage_box_slide" site="slide_rr" gear="0 1 0 0 0 0"/>
  </actuator>
</mujoco>
