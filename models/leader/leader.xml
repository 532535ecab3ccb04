<!-- Kinematic leader (virtual reference vehicle). See README.md beside this file. -->
<mujoco model="leader">
  <compiler angle="radian"/>
  <worldbody>
    <!-- A mocap body: its pose is set from the leader's trajectory every control step; it has no dof and no
         dynamics. It must end up a direct child of the world, which MjSpec.attach to a world frame gives. -->
    <body name="body" mocap="true">
      <geom name="marker" type="cylinder" size="0.35 0.05" contype="0" conaffinity="0" mass="0" group="1"
            rgba="0.1 0.4 0.9 0.6"/>
      <geom name="heading" type="box" pos="0.45 0 0" size="0.25 0.04 0.04" contype="0" conaffinity="0"
            mass="0" group="1" rgba="0.1 0.4 0.9 1"/>
      <site name="center" pos="0 0 0" size="0.05"/>
    </body>
  </worldbody>
</mujoco>
