<!--
  Flat floor scene. Physics options shared by every composed twin live here.
  Floor friction is a parameter: the twin writes it into the tyre/skid geoms (priority 2) at run time.
-->
<mujoco model="flat">
  <compiler angle="radian" autolimits="true"/>
  <!-- raised impratio against friction creep of rigid wheels and a parked trailer. Elliptic cone: the same grip
       in every direction whatever the world heading (the pyramidal one capped |Fx| + |Fy| in world axes);
       its Newton line search needs more than 10 iterations or light wheels spin up (see README) -->
  <!-- 4 ms step: the composed twin sets it from TwinConfig.physics_dt_s (twin.config.PHYSICS_DT_S, docs/twin.md
       "Physics step") -->
  <option timestep="0.004" integrator="implicitfast" cone="elliptic" impratio="10"
          solver="Newton" iterations="30" ls_iterations="20" tolerance="1e-8">
    <!-- vehicle + trailer form one constraint island: island discovery only costs time (README) -->
    <flag island="disable"/>
  </option>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.55" rgb2="0.45 0.45 0.45" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="0 0 0.05" material="grid" group="0" contype="1" conaffinity="1"
          priority="1" condim="3" friction="0.8 0.005 0.0001"/>
  </worldbody>
</mujoco>
