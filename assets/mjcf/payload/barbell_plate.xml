<!--
  Barbell plates (paper Sec. VI-A) as ONE rigid body welded to the trailer at its payload_mount site.
  Mass, inertia and stack thickness are parameters written by twin.payload at run time
  (cast-iron disc, radius 0.15 m); the values here are a 10 kg placeholder. SI units.
-->
<mujoco model="barbell_plate">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="plate">
      <inertial pos="0 0 0.01" mass="10" diaginertia="0.057 0.057 0.1125"/>
      <geom name="plate" type="cylinder" size="0.15 0.01" pos="0 0 0.01" contype="0" conaffinity="0"
            group="2" density="0" rgba="0.25 0.25 0.25 1"/>
    </body>
  </worldbody>
</mujoco>
