<!-- Planar AUV of Peng et al. 2015 (Table 1). See README.md beside this file for the model card. -->
<mujoco model="auv">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" mass="0" group="1"/>
    </default>
    <default class="planar">
      <joint limited="false" damping="0" armature="0" frictionloss="0"/>
    </default>
  </default>

  <worldbody>
    <!-- The body is a child of the world (through the scene's attachment frame), so the slides are world-frame
         x (north) and y (east) and the hinge is the yaw psi about the frame's z axis. No heave, roll or pitch
         joint exists: depth, roll and pitch are locked by construction. -->
    <body name="hull">
      <joint name="x" class="planar" type="slide" axis="1 0 0"/>
      <joint name="y" class="planar" type="slide" axis="0 1 0"/>
      <joint name="yaw" class="planar" type="hinge" axis="0 0 1"/>
      <!-- MuJoCo's (isotropic) rigid-body mass. The plant injects the wrench that makes this body follow
           eq. (3) with Table 1's anisotropic M exactly, whatever these numbers are; the scene sets them to the
           rigid part of M (VehicleParams.rigid_mass_kg / rigid_inertia_kgm2). Ixx = Iyy = Izz satisfies the
           triangle inequality and is irrelevant in the plane. -->
      <inertial pos="0 0 0" mass="180" diaginertia="60 60 60"/>
      <geom name="hull" class="visual" type="ellipsoid" size="1.0 0.25 0.25" rgba="0.95 0.75 0.1 1"/>
      <geom name="fin" class="visual" type="box" pos="-0.9 0 0" size="0.08 0.02 0.3" rgba="0.2 0.2 0.2 1"/>
      <geom name="nose" class="visual" type="sphere" pos="0.95 0 0" size="0.06" rgba="0.8 0.1 0.1 1"/>
      <site name="center" pos="0 0 0" size="0.05"/>
      <site name="bow" pos="1.0 0 0" size="0.03"/>
      <site name="stern" pos="-1.0 0 0" size="0.03"/>
    </body>
  </worldbody>
</mujoco>
