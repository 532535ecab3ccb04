"""The first step of the dynamic-surface containment design for ONE follower (eqs. 58 and 60'), from its own
measurement and its inbox only.

These are the per-vehicle forms of :func:`controllers.dsc.coordinate_error` and
:func:`controllers.dsc.virtual_control` (which do the same for the whole fleet at once, from a
:class:`controllers.messages.Messages`). With ``own`` follower i's :class:`~controllers.interface.Measurement`
and ``inbox`` its :class:`~controllers.interface.Message` s (one per in-neighbour j, weight a_ij):

    z1_i    = R(psi_i)^T sum_j a_ij (eta_i - eta_j)                                   (58)
    alpha_i = (1/d_i) ( -k1 z1_i + R(psi_i)^T sum_j a_ij eta_dot_j ),  d_i = sum_j a_ij  (60')

where j runs over follower and leader neighbours alike (eta_j is a leader's phi, eta_dot_j its phi_dot, and a
follower's R(psi_j) nu_j), and the yaw entry of every difference eta_i - eta_j is wrapped to (-pi, pi] before
it is weighted and summed. Sums run in inbox order, so with the testbed's inbox order (node order) each
result equals the fleet function's row bit for bit (tests/test_baselines.py checks it; see there for when it
need not).

Plain Python floats inside (a follower's inbox holds a handful of messages: a per-message numpy call costs
more than the arithmetic), numpy arrays out. Never imports mujoco or auv_mujoco.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controllers.interface import LawError, Measurement, Message

__all__ = ["containment_error", "in_degree", "pose_error_sum", "rate_sum", "rotate_to_body", "virtual_velocity",
           "wrap_angle"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(angle_rad: float) -> float:
    """One angle wrapped to (-pi, pi] [rad]: the same operations, in the same order, as
    :func:`controllers.dsc.wrap_angle` (Python's float ``%`` is numpy's ``mod``: fmod, then + 2 pi if the sign
    differs)."""
    w = (angle_rad + _PI) % _TWO_PI - _PI
    return _PI if w == -_PI else w


def _to_body(psi_rad: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return c * x + s * y, -s * x + c * y, z


def rotate_to_body(psi_rad: float, x: float, y: float, z: float) -> np.ndarray:
    """R(psi)^T [x, y, z] (3,): the same operations as :func:`controllers.dsc.world_to_body`."""
    return np.array(_to_body(psi_rad, x, y, z))


def _floats(v: Sequence[float] | np.ndarray) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def in_degree(inbox: Sequence[Message]) -> float:
    """d_i = sum_j a_ij, summed in inbox order; a LawError if the inbox is empty."""
    d = 0.0
    for msg in inbox:
        d += msg.weight
    if not d > 0.0:
        raise LawError("inbox: this follower has no in-neighbour (d_i = 0); Assumption 1 needs a directed path "
                       "from a leader to every follower")
    return d


def containment_error(own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
    """z1 of eq. (58) for one follower, in its body frame.

    Args:
        own: the follower's measurement (only eta is used).
        inbox: its in-neighbours' messages (pose eta and weight a_ij of each).

    Returns:
        (3,) z1 [m, m, rad] (a fresh array); yaw differences wrapped to (-pi, pi] before they are summed.
    """
    return rotate_to_body(own.eta[2].item(), *pose_error_sum(own, inbox))


def pose_error_sum(own: Measurement, inbox: Sequence[Message]) -> tuple[float, float, float]:
    """sum_j a_ij (eta_i - eta_j), world frame, in inbox order (the yaw differences wrapped to (-pi, pi] first)."""
    xi, yi, psi = own.eta.tolist()  # Python floats: ~10x cheaper arithmetic than numpy scalars, same IEEE results
    sx = sy = sp = 0.0
    for msg in inbox:
        w = msg.weight
        xj, yj, pj = msg.eta.tolist()
        sx += w * (xi - xj)
        sy += w * (yi - yj)
        sp += w * wrap_angle(psi - pj)
    return sx, sy, sp


def rate_sum(inbox: Sequence[Message]) -> tuple[float, float, float]:
    """sum_j a_ij eta_dot_j, world frame, in inbox order."""
    fx = fy = fp = 0.0
    for msg in inbox:
        w = msg.weight
        vx, vy, vp = msg.eta_dot.tolist()
        fx += w * vx
        fy += w * vy
        fp += w * vp
    return fx, fy, fp


def virtual_velocity(own: Measurement, inbox: Sequence[Message], z1: np.ndarray,
                     k1: Sequence[float] | np.ndarray) -> np.ndarray:
    """alpha of eq. (60') for one follower, body frame.

    Uses sum_j a_ij R_i^T R_j nu_j = R_i^T sum_j a_ij eta_dot_j: the neighbours' world-frame rates, as they
    broadcast them (:attr:`Message.eta_dot`).

    Args:
        own: the follower's measurement (only psi is used).
        inbox: its in-neighbours' messages (eta_dot and weight of each).
        z1: (3,) this step's eq. (58) error.
        k1: (3,) per-axis gain [1/s].

    Returns:
        (3,) alpha [m/s, m/s, rad/s] (a fresh array).

    Raises:
        LawError: the inbox is empty (d_i = 0), which breaks Assumption 1.
    """
    d = in_degree(inbox)
    bx, by, bp = _to_body(own.eta[2].item(), *rate_sum(inbox))
    (kx, ky, kp), (zx, zy, zp) = _floats(k1), _floats(z1)
    # elementwise as controllers.dsc.virtual_control: (-k1 * z1 + feed) / d
    return np.array(((-kx * zx + bx) / d, (-ky * zy + by) / d, (-kp * zp + bp) / d))
