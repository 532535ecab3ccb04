"""Frames and angles: the paper's eta = [x north, y east, psi yaw], nu = [u, v, r] body frame.

MuJoCo's world is used directly as the paper's horizontal plane: MuJoCo x = north, MuJoCo y = east, and the
yaw hinge turns about MuJoCo +z, so the paper's psi is MuJoCo's hinge angle and R(psi) maps body to world as in
eq. (3). MuJoCo's frame is right-handed, so its +z axis is the paper's *down* axis (north x east = down): a
positive psi turns north towards east, as in the paper. Nothing depends on z (the motion is planar, gravity is
off); plots show north up and east right. This is the one place where that convention is written down.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(angle_rad, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi  # [-pi, pi)
    return np.where(w == -np.pi, np.pi, w)


def rotation(psi_rad: np.ndarray) -> np.ndarray:
    """R(psi) of eq. (3): shape (..., 3, 3), maps body-frame rates to world-frame eta_dot."""
    psi = np.asarray(psi_rad, dtype=float)
    c, s = np.cos(psi), np.sin(psi)
    R = np.zeros(psi.shape + (3, 3))
    R[..., 0, 0] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 1, 1] = c
    R[..., 2, 2] = 1.0
    return R


def body_to_world(psi_rad: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """eta_dot = R(psi) nu, vectorised: psi (M,), v_body (M, 3) -> (M, 3)."""
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    out = np.empty_like(v_body, dtype=float)
    out[..., 0] = c * v_body[..., 0] - s * v_body[..., 1]
    out[..., 1] = s * v_body[..., 0] + c * v_body[..., 1]
    out[..., 2] = v_body[..., 2]
    return out


def world_to_body(psi_rad: np.ndarray, v_world: np.ndarray) -> np.ndarray:
    """nu = R(psi)^T eta_dot, vectorised: psi (M,), v_world (M, 3) -> (M, 3)."""
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    out = np.empty_like(v_world, dtype=float)
    out[..., 0] = c * v_world[..., 0] + s * v_world[..., 1]
    out[..., 1] = -s * v_world[..., 0] + c * v_world[..., 1]
    out[..., 2] = v_world[..., 2]
    return out
