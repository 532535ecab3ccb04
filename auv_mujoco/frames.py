"""Frames and angles: the paper's eta = [x north, y east, psi yaw], nu = [u, v, r] body frame.

MuJoCo's world is used directly as the paper's horizontal plane: MuJoCo x = north, MuJoCo y = east, and the
yaw hinge turns about MuJoCo +z, so the paper's psi is MuJoCo's hinge angle and R(psi) maps body to world as in
eq. (3). MuJoCo's frame is right-handed, so its +z axis is the paper's *down* axis (north x east = down): a
positive psi turns north towards east, as in the paper. Nothing depends on z (the motion is planar, gravity is
off); plots show north up and east right. This is the one place where that convention is written down; its
conversion to ROS's ENU and forward-left-up frames (the MCAP export) is :mod:`auv_mujoco.sinks.ros_frames`.
"""

from __future__ import annotations

# The planar state's size, the rotations and the yaw wrap are written once, in the planar maths module the laws use
# too (the laws must not depend on this package, so it lives beside them).
from controllers.planar import DOF, body_to_world, world_to_body, wrap_angle

__all__ = ["DOF", "body_to_world", "world_to_body", "wrap_angle"]
