<!--
  Bumpy scene: an 80 m x 40 m heightfield (x in [-20, 60] m, y in [-20, 20] m, 5 cm cells) of
  brick-like pavers with random height offsets and a manhole-sized dip. The elevation samples are
  generated from the seed by twin.terrain and written into the compiled model. Nominal surface z = 0.
  A plane 4 cm below catches anything that leaves the heightfield.
-->
<mujoco model="bumpy">
  <compiler angle="radian" autolimits="true"/>
  <!-- 4 ms step: the composed twin sets it from TwinConfig.physics_dt_s (twin.config.PHYSICS_DT_S, docs/twin.md
       "Physics step") -->
  <!-- elliptic cone, ls_iterations 20: as flat.xml (README) -->
  <option timestep="0.004" integrator="implicitfast" cone="elliptic" impratio="10"
          solver="Newton" iterations="30" ls_iterations="20" tolerance="1e-8">
    <!-- vehicle + trailer form one constraint island: island discovery only costs time (README) -->
    <flag island="disable"/>
  </option>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <asset>
    <!-- size: radius_x radius_y elevation_z base_z; the heightfield spans z in [-0.03, +0.012] m -->
    <hfield name="terrain" nrow="801" ncol="1601" size="40 20 0.042 0.05"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.6 0.45 0.35" rgb2="0.5 0.38 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="hfield" hfield="terrain" pos="20 0 -0.03" material="grid" group="0"
          contype="1" conaffinity="1" priority="1" condim="3" friction="0.8 0.005 0.0001"/>
    <geom name="safety_floor" type="plane" pos="0 0 -0.04" size="0 0 0.05" group="0" contype="1" conaffinity="1"
          priority="1" condim="3" friction="0.8 0.005 0.0001" rgba="0.3 0.3 0.3 1"/>
  </worldbody>
</mujoco>
