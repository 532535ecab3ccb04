"""The testbed's planar frames in ROS's conventions (REP 103, REP 105), for the MCAP export.

The testbed (:mod:`auv_mujoco.frames`): eta = [x north, y east, psi], psi from north towards east (about the
down axis), body velocities and forces [u surge forward, v sway to starboard, r yaw rate about the body's down
axis] (forward-right-down, FRD). ROS: the world frame ``map`` is ENU (x east, y north, z up), a body frame is
forward-left-up (FLU), yaw is about up, from east towards north. So, for a vehicle at eta:

* position (x, y, z)_ENU = (y_east, x_north, 0);
* yaw_ENU = pi/2 - psi, the orientation the quaternion (0, 0, sin(yaw_ENU / 2), cos(yaw_ENU / 2)) (x, y, z, w):
  the map-from-body rotation of the FLU body frame, R_ENU<-FLU = R_ENU<-NED R(psi) R_FRD<-FLU = Rz(pi/2 - psi);
* a body vector (a, b, c) of the testbed's [u, v, r] layout, i.e. (forward, starboard, about down), is
  linear (a, -b, 0) and angular (0, 0, -c) in FLU: a twist from nu, a wrench (force, torque) from tau.
"""

from __future__ import annotations

import numpy as np

__all__ = ["body_to_flu", "position_enu", "quaternion_enu", "yaw_enu"]


def position_enu(eta: np.ndarray) -> np.ndarray:
    """(..., 3) [north m, east m, psi] -> (..., 3) ENU position [east m, north m, 0]."""
    eta = np.asarray(eta, dtype=float)
    out = np.zeros(eta.shape[:-1] + (3,))
    out[..., 0], out[..., 1] = eta[..., 1], eta[..., 0]
    return out


def yaw_enu(psi_rad: np.ndarray) -> np.ndarray:
    """The ENU yaw of the FLU body frame, rad, from the testbed's heading psi (from north towards east)."""
    return np.pi / 2 - np.asarray(psi_rad, dtype=float)


def quaternion_enu(psi_rad: np.ndarray) -> np.ndarray:
    """(...,) psi -> (..., 4) [x, y, z, w], the orientation of the FLU body frame in ENU (a turn about z up)."""
    half = yaw_enu(psi_rad) / 2
    out = np.zeros(np.shape(half) + (4,))
    out[..., 2], out[..., 3] = np.sin(half), np.cos(half)
    return out


def body_to_flu(v_body: np.ndarray) -> np.ndarray:
    """(..., 3) [forward, starboard, about down] -> (..., 6) FLU [x, y, z linear; x, y, z angular] = [a, -b, 0,
    0, 0, -c]: geometry_msgs/Twist from nu [m/s, m/s, rad/s], geometry_msgs/Wrench from tau [N, N, N m]."""
    v = np.asarray(v_body, dtype=float)
    out = np.zeros(v.shape[:-1] + (6,))
    out[..., 0], out[..., 1], out[..., 5] = v[..., 0], -v[..., 1], -v[..., 2]
    return out
