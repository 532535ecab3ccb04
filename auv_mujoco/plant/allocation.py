"""Thrust allocation in the horizontal plane: body-frame command tau = [X, Y, N] -> thruster forces.

Thruster j at body position (x_j, y_j) pushing along the body-plane angle a_j (from the surge axis towards
sway) with force T_j contributes the column

    b_j = [cos a_j, sin a_j, x_j sin a_j - y_j cos a_j]      (N = x F_y - y F_x)

of the allocation matrix B (3 x n), so tau = B T.

**Weighted pseudo-inverse.** T = P tau with P = W B^T (B W B^T)^-1 minimises sum_j T_j^2 / w_j subject to
B T = tau; the weight of a thruster is its squared capacity w_j = max(T_fwd, T_rev)^2, so the demand is shared
in proportion to what each thruster can give.

**Saturation-aware redistribution** (the redistributed pseudo-inverse; Bodson 2002, "Evaluation of
optimization methods for control allocation", J. Guidance Control Dyn. 25(4), section on redistributed
pseudo-inverse): allocate with the free thrusters; clip those that leave their range [-T_rev, T_fwd] and fix
them; allocate the rest of the demand, tau - B_fixed T_fixed, to the thrusters still free; repeat until no free
thruster is clipped (at most n rounds). When the free thrusters cannot produce the remaining demand exactly
(rank < 3) the pseudo-inverse gives its least-squares part.

The pseudo-inverse of every subset of free thrusters is computed once, at set-up, with numpy.linalg (a table
of 2^n matrices, n <= MAX_THRUSTERS); the per-step work is only products, sums and comparisons, written in one
fixed order, so the numpy reference here and the C transcription (auv_native.c, ``auv_thrusters_step``) agree
bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auv_mujoco.frames import DOF

MAX_THRUSTERS = 8
"""Thrusters per vehicle (the subset table has 2^n entries)."""


def allocation_matrix(position_m: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """B (3, n) of thrusters at body positions (n, 2) pushing along body-plane angles (n,)."""
    p = np.asarray(position_m, dtype=float).reshape(-1, 2)
    a = np.asarray(angle_rad, dtype=float).reshape(-1)
    c, s = np.cos(a), np.sin(a)
    return np.stack([c, s, p[:, 0] * s - p[:, 1] * c])


def spans_every_direction(B: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[bool, str]:
    """Whether thrust within [lo, hi] (lo <= 0 <= hi) can produce a body-frame force in every direction.

    That holds when the generators {+b_j : hi_j > 0} and {-b_j : lo_j < 0} positively span R^3, i.e. when
    they span R^3 linearly and some strictly positive combination of them is zero (Davis 1954, "Theory of
    positive linear dependence", Amer. J. Math. 76(4)); the second part is a linear-programming feasibility
    problem (scipy.optimize.linprog).

    Returns:
        (ok, reason): reason says what fails ("" when ok).
    """
    gens = [B[:, j] for j in range(B.shape[1]) if hi[j] > 0] + [-B[:, j] for j in range(B.shape[1]) if lo[j] < 0]
    if not gens:
        return False, "no thruster can push (every max_forward_N and max_reverse_N is 0)"
    G = np.stack(gens, axis=1)
    rank = int(np.linalg.matrix_rank(G, tol=1e-9))
    if rank < DOF:
        return False, (f"the allocation matrix has rank {rank} < {DOF} (some combination of surge, sway and "
                       "yaw cannot be produced)")
    from scipy.optimize import linprog  # only when a vehicle declares thrusters (scipy is slow to import)

    # find lambda >= 1 with G lambda = 0 (feasible iff a strictly positive combination is zero)
    res = linprog(np.zeros(G.shape[1]), A_eq=G, b_eq=np.zeros(DOF), bounds=[(1.0, None)] * G.shape[1],
                  method="highs")
    if res.status != 0:
        return False, ("some body-frame force direction cannot be produced within the thrust limits "
                       "(e.g. forward-only thrusters cannot brake): add reverse thrust or a thruster")
    return True, ""


def subset_pseudo_inverses(B: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """P_S = W_S B_S^T (B_S W_S B_S^T)^+ for every subset S of the n thrusters (bit j of the index: j free).

    Returns:
        (2^n, n, 3): row j of entry S is thruster j's share of the demand (zero when j is not in S).
    """
    n = B.shape[1]
    out = np.zeros((1 << n, n, DOF))
    for mask in range(1, 1 << n):
        idx = [j for j in range(n) if mask >> j & 1]
        Bs = B[:, idx]
        W = np.diag(weights[idx])
        out[mask, idx, :] = W @ Bs.T @ np.linalg.pinv(Bs @ W @ Bs.T, rcond=1e-12)
    return out


def allocate(
    tau_cmd: np.ndarray,
    count: np.ndarray,
    B: np.ndarray,
    P: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    out_thrust: np.ndarray,
    out_saturated: np.ndarray,
) -> None:
    """Redistributed weighted pseudo-inverse for M vehicles (numpy reference of ``auv_thrusters_step``).

    Args:
        tau_cmd: (M, 3) body-frame commands.
        count: (M,) thrusters of each vehicle (those beyond it are padding: B column 0, lo = hi = 0).
        B: (M, 3, n) allocation matrices; P: (M, 2^n, n, 3) subset pseudo-inverses; lo, hi: (M, n).
        out_thrust: (M, n) the thrust commands, within [lo, hi] (written).
        out_saturated: (M, n) 1.0 where the allocation clipped a thruster's share, else 0.0 (written).
    """
    m, n = lo.shape
    rows = np.arange(m)
    free = (np.left_shift(1, count) - 1).astype(np.int64)
    T = out_thrust
    T[...] = 0.0
    out_saturated[...] = 0.0
    r = np.array(tau_cmd, dtype=float)
    for _ in range(n):
        Ps = P[rows, free]  # (M, n, 3)
        newly = np.zeros(m, dtype=np.int64)
        for j in range(n):
            is_free = (free >> j & 1) == 1
            t = (Ps[:, j, 0] * r[:, 0] + Ps[:, j, 1] * r[:, 1]) + Ps[:, j, 2] * r[:, 2]
            over, under = is_free & (t > hi[:, j]), is_free & (t < lo[:, j])
            t = np.where(over, hi[:, j], np.where(under, lo[:, j], t))
            T[:, j] = np.where(is_free, t, T[:, j])
            clipped = over | under
            out_saturated[:, j] = np.where(clipped, 1.0, out_saturated[:, j])
            newly |= np.where(clipped, np.int64(1) << j, 0)
        if not newly.any():
            break
        free &= ~newly
        # the demand left for the free thrusters: tau - sum over fixed j of b_j T_j (ascending j)
        r = np.array(tau_cmd, dtype=float)
        for j in range(n):
            fixed = (free >> j & 1) == 0
            for a in range(DOF):
                r[:, a] = np.where(fixed, r[:, a] - B[:, a, j] * T[:, j], r[:, a])
        if not free.any():
            break


def body_force(B: np.ndarray, thrust: np.ndarray) -> np.ndarray:
    """tau = B T summed over the thrusters in ascending order: (M, 3, n), (M, n) -> (M, 3)."""
    out = np.zeros((B.shape[0], DOF))
    for j in range(B.shape[2]):
        for a in range(DOF):
            out[:, a] = out[:, a] + B[:, a, j] * thrust[:, j]
    return out


def stack_tables(tables: Sequence[np.ndarray], n_max: int) -> np.ndarray:
    """Pad per-vehicle subset tables (2^n_i, n_i, 3) to (2^n_max, n_max, 3) and stack them."""
    out = np.zeros((len(tables), 1 << n_max, n_max, DOF))
    for i, t in enumerate(tables):
        k = t.shape[1]
        out[i, : 1 << k, :k] = t
    return out
