"""Hydrodynamics of eq. (3) with Table 1 (pure numpy, vectorised over M vehicles; no MuJoCo).

    M nu_dot = -C(nu) nu - D(nu) nu - g(eta) - tau_w + tau,   g = 0 in the horizontal plane.

With an irrotational ocean current V_c (world frame, held constant over a step), nu_c = R(psi)^T V_c and
nu_r = nu - nu_c, Fossen's split M = M_RB + M_A gives (docs/equations.md):

    M nu_dot = tau - tau_w - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r - M_A S(r) nu_c,

which reduces to eq. (3) exactly when V_c = 0 (C_RB(nu) nu + C_A(nu) nu = Table 1's C(nu) nu).
"""

from __future__ import annotations

import numpy as np

from auv_mujoco.frames import DOF
from auv_mujoco.plant.params import FleetParams


def coriolis_matrix(nu: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """C(nu) of Table 1 (skew-symmetric): c13 = -m22 v, c23 = m11 u, c31 = m22 v, c32 = -m11 u.

    Args:
        nu: (..., 3) body velocity [u, v, r].
        mass: (..., 3) [m11, m22, m33].
    Returns:
        (..., 3, 3).
    """
    u, v = nu[..., 0], nu[..., 1]
    C = np.zeros(nu.shape[:-1] + (DOF, DOF))
    C[..., 0, 2] = -mass[..., 1] * v
    C[..., 1, 2] = mass[..., 0] * u
    C[..., 2, 0] = mass[..., 1] * v
    C[..., 2, 1] = -mass[..., 0] * u
    return C


def damping_matrix(nu: np.ndarray, d_lin: np.ndarray, d_quad: np.ndarray) -> np.ndarray:
    """D(nu) = diag(d_lin + d_quad |nu|) of Table 1: (..., 3) -> (..., 3, 3)."""
    d = d_lin + d_quad * np.abs(nu)
    D = np.zeros(nu.shape[:-1] + (DOF, DOF))
    D[..., 0, 0], D[..., 1, 1], D[..., 2, 2] = d[..., 0], d[..., 1], d[..., 2]
    return D


def coriolis_times_nu(nu: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """C(nu) nu = [-m22 v r, m11 u r, (m22 - m11) u v] for any diagonal mass (M_RB, M_A or M): (M,3)."""
    u, v, r = nu[..., 0], nu[..., 1], nu[..., 2]
    out = np.empty(np.broadcast_shapes(nu.shape, mass.shape))
    out[..., 0] = -mass[..., 1] * v * r
    out[..., 1] = mass[..., 0] * u * r
    out[..., 2] = (mass[..., 1] - mass[..., 0]) * u * v
    return out


def damping_times_nu(nu: np.ndarray, d_lin: np.ndarray, d_quad: np.ndarray) -> np.ndarray:
    """D(nu) nu = (d_lin + d_quad |nu|) * nu, element-wise: (M,3)."""
    return (d_lin + d_quad * np.abs(nu)) * nu


def hydro_force(nu: np.ndarray, p: FleetParams, nu_current: np.ndarray | None = None) -> np.ndarray:
    """The state-dependent part h(nu) so that M nu_dot = tau - tau_w - h: (M, 3) body frame [N, N, N m].

    Args:
        nu: (M, 3) body velocity.
        p: stacked parameters.
        nu_current: (M, 3) current velocity in each body frame R^T V_c (r component 0), or None for no current.
    """
    if nu_current is None:
        return coriolis_times_nu(nu, p.mass) + damping_times_nu(nu, p.d_lin, p.d_quad)
    nu_r = nu - nu_current
    r = nu[..., 2]
    # M_A S(r) nu_c with S(r) nu_c = [-r v_c, r u_c, 0]
    ma_s_nuc = np.zeros_like(nu)
    ma_s_nuc[..., 0] = -p.added[..., 0] * r * nu_current[..., 1]
    ma_s_nuc[..., 1] = p.added[..., 1] * r * nu_current[..., 0]
    return (
        coriolis_times_nu(nu, p.rigid)
        + coriolis_times_nu(nu_r, p.added)
        + damping_times_nu(nu_r, p.d_lin, p.d_quad)
        + ma_s_nuc
    )


def nu_dot(
    nu: np.ndarray,
    tau: np.ndarray,
    tau_w: np.ndarray,
    p: FleetParams,
    nu_current: np.ndarray | None = None,
) -> np.ndarray:
    """Body-frame acceleration of eq. (3): nu_dot = M^-1 (tau - tau_w - h(nu)), (M, 3)."""
    return (tau - tau_w - hydro_force(nu, p, nu_current)) / p.mass


def unknown_dynamics(
    nu: np.ndarray,
    tau: np.ndarray,
    tau_w: np.ndarray,
    p: FleetParams,
    mass_nominal: np.ndarray,
    nu_current: np.ndarray | None = None,
) -> np.ndarray:
    """The f of eq. (5) that the network must learn: Mbar nu_dot = -f + tau, so f = tau - Mbar nu_dot.

    Without a current this is f = Mbar M^-1 (C nu + D nu + tau_w) + (I - Mbar M^-1) tau.
    """
    return tau - mass_nominal * nu_dot(nu, tau, tau_w, p, nu_current)


def kinetic_energy(nu: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """1/2 nu^T M nu per vehicle: (..., 3) -> (...)."""
    return 0.5 * np.sum(mass * nu * nu, axis=-1)


WRENCH_COMPONENTS = ("thrust", "disturbance", "damping", "added_coriolis", "added_mass", "current")
"""The parts of the wrench the force callback writes into xfrc_applied (body frame [N, N, N m]); their sum is
M_RB nu_dot + C_RB(nu) nu = m_RB (nu_dot + S(r) nu), what MuJoCo's rigid body integrates."""


def wrench_components(nu: np.ndarray, tau: np.ndarray, tau_w: np.ndarray, p: FleetParams,
                      nu_current: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The xfrc_applied wrench of eq. (3) split into its parts, body frame, (..., M, 3) each [N, N, N m].

    thrust tau; disturbance -tau_w; damping -D(nu) nu and added_coriolis -C_A(nu) nu (still water, at nu);
    current: what the current changes in them, C_A(nu) nu + D(nu) nu - (C_A(nu_r) nu_r + D(nu_r) nu_r +
    M_A S(r) nu_c); added_mass: the added-mass reaction -M_A nu_dot, with nu_dot of eq. (3). Their sum is
    tau - tau_w - (h(nu) - C_RB(nu) nu) - M_A nu_dot = M_RB nu_dot + C_RB(nu) nu.

    Args:
        nu: (..., M, 3) body velocities; tau, tau_w: the force applied and the disturbance, same shape.
        p: the fleet's parameters ((M, 3) arrays broadcast over the leading axes).
        nu_current: (..., M, 3) R(psi)^T V_c, or None without a current.
    """
    still_d = -damping_times_nu(nu, p.d_lin, p.d_quad)
    still_c = -coriolis_times_nu(nu, p.added)
    if nu_current is None:
        current = np.zeros_like(nu)
    else:
        current = -(hydro_force(nu, p, nu_current) - coriolis_times_nu(nu, p.rigid)) - still_d - still_c
    acc = (tau - tau_w - hydro_force(nu, p, nu_current)) / p.mass
    return {"thrust": np.array(tau, dtype=float), "disturbance": -np.asarray(tau_w, dtype=float),
            "damping": still_d, "added_coriolis": still_c, "added_mass": -p.added * acc, "current": current}
