"""The follower's own rigid-body, added-mass and damping terms of eq. (3), for model-based laws.

Eq. (3) of Peng et al. (2015), docs/equations.md (g = 0 in the horizontal plane):

    M nu_dot = -C(nu) nu - D(nu) nu - tau_w + tau,      M = diag(m11, m22, m33)
    C(nu) nu = [-m22 v r,  m11 u r,  (m22 - m11) u v]
    D(nu) nu = [(d11 + d11q |u|) u,  (d22 + d22q |v|) v,  (d33 + d33q |r|) r]

and the kinematics eta_dot = R(psi) nu, so that d/dt (R nu) = R (nu_dot + S(r) nu) with S(r) nu = [-r v, r u, 0].
Plain Python floats (three axes), numpy arrays out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.interface import VehicleModel

__all__ = ["coriolis_damping", "transport"]


def coriolis_damping(vehicle: VehicleModel, nu: Sequence[float] | np.ndarray) -> np.ndarray:
    """C(nu) nu + D(nu) nu of eq. (3) for one vehicle [N, N, N m] (3,).

    Args:
        vehicle: the follower's true model (mass diagonal, linear and quadratic damping).
        nu: (3,) body velocity [u, v, r] [m/s, m/s, rad/s].
    """
    u, v, r = np.asarray(nu, dtype=float).tolist()
    m11, m22, _ = vehicle.mass
    (l1, l2, l3), (q1, q2, q3) = vehicle.d_lin, vehicle.d_quad
    return np.array((-m22 * v * r + (l1 + q1 * abs(u)) * u,
                     m11 * u * r + (l2 + q2 * abs(v)) * v,
                     (m22 - m11) * u * v + (l3 + q3 * abs(r)) * r))


def transport(nu: Sequence[float] | np.ndarray) -> np.ndarray:
    """S(r) nu = [-r v, r u, 0] (3,): d/dt (R(psi) nu) = R(psi) (nu_dot + S(r) nu) [m/s^2, m/s^2, rad/s^2]."""
    u, v, r = np.asarray(nu, dtype=float).tolist()
    return np.array((-r * v, r * u, 0.0))
