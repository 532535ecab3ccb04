"""Preallocated run record (no per-step appends) and the derived signals computed after the run.

Array layout (K samples, M followers, L leaders; SI units, float64) is the run directory's `trajectory.npz`
(README "The run directory"). Signals are sampled at the start t_k of a control step; inputs (tau, tau_w)
are the values held over [t_k, t_k+1).

The record lives in one anonymous memory map (:func:`allocate`), not in numpy-owned memory: numpy advises the
kernel to back every large array with transparent huge pages (``madvise(MADV_HUGEPAGE)``), and faulting those
in cost 1.2-2.1 s per 280 MB on the project's machine (a VM: each huge page the guest has not used yet costs the
host 512 faults) against 0.2 s for ordinary pages. The map is populated by the kernel when it is made
(``MAP_POPULATE``, 0.14-0.17 s per 280 MB here), so the first-touch cost stays out of the loop's time, and
nothing is written up front: the rows never written (a run stopped early) are set to NaN when the record is
read (:meth:`Recorder.trimmed`), so the arrays look as if NaN-filled from the start.
"""

from __future__ import annotations

import math
import mmap
from dataclasses import dataclass, field

import numpy as np

from auv_mujoco.analysis import metrics
from auv_mujoco.analysis.clearance import clearance_record
from auv_mujoco.frames import world_to_body
from auv_mujoco.plant.hydrodynamics import WRENCH_COMPONENTS, wrench_components
from auv_mujoco.plant.params import FleetParams
from auv_mujoco.world.graph import Graph
from controllers.planar import DOF, edge_rank, edge_sum, pose_error_terms

PER_FOLLOWER_3 = ("eta", "nu", "tau", "tau_w", "f", "f_hat", "z1", "z2", "nu_d", "nu_hat")
"""Recorded (K, M, 3) signals of the batched DSC laws (the default layout)."""
BASE_3 = ("eta", "nu", "tau", "tau_w", "f", "z1")
"""Recorded (K, M, 3) signals of every run (z1: eq. 58 from the true states, filled after a per-vehicle run)."""

THRUSTER_SIGNALS = ("tau_cmd", "thrust_N", "thrust_saturated")
"""Recorded only when a follower has thrusters (docs/thrusters.md): the law's command tau_cmd (K, M, 3) (then
`tau` is the force the thrusters achieved), each thruster's thrust (K, M, n) and whether the allocation had to
clip it (K, M, n; 1.0 or 0.0). Thrusters beyond a follower's own count are padding (thrust 0)."""


_ALIGN = 64
"""Byte alignment of each array in the map (a cache line)."""


def record_shapes(n_steps: int, n_followers: int, n_leaders: int, every: int = 1,
                  signals: dict[str, tuple[int, ...]] | None = None, n_thrusters: int = 0,
                  current_per_vehicle: bool = False) -> dict[str, tuple[int, ...]]:
    """The arrays a :class:`Recorder` allocates, name -> shape, in the order of the map: ceil(n_steps / every)
    samples of the testbed's signals (the DSC layout when ``signals`` is None, else BASE_3 and the laws' declared
    signals, each (K, M, *shape)), and the thrusters' when ``n_thrusters`` > 0. Pure: the memory estimate
    (:mod:`auv_mujoco.loop.budget`) counts the same shapes before anything is allocated. ``current_world`` is
    (K, 3), or (K, M, 3) with ``current_per_vehicle`` (a spatial current field)."""
    k = -(-n_steps // every)  # ceil
    m, nl = n_followers, n_leaders
    shapes: dict[str, tuple[int, ...]] = {"t_s": (k,)}
    for name in PER_FOLLOWER_3 if signals is None else BASE_3:
        shapes[name] = (k, m, DOF)
    if signals is None:
        shapes["w_hat_dot_norm"] = (k, m)
    shapes["leaders_eta"] = (k, nl, DOF)
    shapes["leaders_eta_dot"] = (k, nl, DOF)
    shapes["current_world"] = (k, m, DOF) if current_per_vehicle else (k, DOF)
    for name, shape in (signals or {}).items():
        shapes[name] = (k, m, *shape)
    if n_thrusters:
        shapes["tau_cmd"] = (k, m, DOF)
        shapes["thrust_N"] = (k, m, n_thrusters)
        shapes["thrust_saturated"] = (k, m, n_thrusters)
    return shapes


def layout(shapes: dict[str, tuple[int, ...]]) -> tuple[dict[str, int], int]:
    """Each array's byte offset in the map of :func:`allocate`, and the map's size in bytes (float64 arrays,
    each starting on a cache line; at least one page). Python integers: no overflow for any shape."""
    offsets, size = {}, 0
    for name, shape in shapes.items():
        offsets[name] = size
        size += -(-8 * math.prod(shape) // _ALIGN) * _ALIGN
    return offsets, max(size, mmap.PAGESIZE)


def allocate(shapes: dict[str, tuple[int, ...]]) -> dict[str, np.ndarray]:
    """Float64 arrays of the given shapes, zero until written, in one anonymous memory map of ordinary pages
    (:func:`layout`), populated when made where the system can (Linux ``MAP_POPULATE``; elsewhere each page is
    faulted in by its first write). The map is freed with the last array (or view) that uses it."""
    offsets, size = layout(shapes)
    flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | getattr(mmap, "MAP_POPULATE", 0)
    buf = mmap.mmap(-1, size, flags=flags)
    return {name: np.frombuffer(buf, dtype=np.float64, count=math.prod(shape),
                                offset=offsets[name]).reshape(shape) for name, shape in shapes.items()}


@dataclass
class Recorder:
    """Preallocated arrays for n_steps control steps, keeping one in `every` (rows 0 .. count - 1 written)."""

    n_steps: int
    n_followers: int
    n_leaders: int
    every: int = 1
    signals: dict[str, tuple[int, ...]] | None = None
    """The laws' declared signals (name -> per-follower shape) on top of BASE_3; None: the DSC layout."""
    n_thrusters: int = 0
    current_per_vehicle: bool = False
    """current_world is (K, M, 3) (a spatial field) instead of (K, 3)."""
    arrays: dict[str, np.ndarray] = field(init=False)
    count: int = field(init=False, default=0)
    _filled: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        shapes = record_shapes(self.n_steps, self.n_followers, self.n_leaders, self.every, self.signals,
                               self.n_thrusters, self.current_per_vehicle)
        self.arrays = allocate(shapes)
        self._filled = shapes["t_s"][0]  # rows from here on are NaN (none yet: they are zero until written)

    def wants(self, step: int) -> bool:
        return step % self.every == 0

    def write(self, step: int, **values: np.ndarray | float) -> None:
        """Store one sample (call only when `wants(step)`); the signals not given are NaN in that row."""
        j = step // self.every
        a = self.arrays
        for name, v in values.items():
            a[name][j] = v
        if len(values) < len(a):
            for name in a.keys() - values.keys():
                a[name][j] = np.nan
        self.count = j + 1

    def trimmed(self) -> dict[str, np.ndarray]:
        """The arrays cut to what was written (views); the rows after it are set to NaN (once)."""
        if self.count < self._filled:
            for v in self.arrays.values():
                v[self.count : self._filled] = np.nan
            self._filled = self.count
        return {k: v[: self.count] for k, v in self.arrays.items()}


def derived_signals(arrays: dict[str, np.ndarray], graph: Graph,
                    hull_semi_axes: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Targets phi_d (eq. 8), each follower's planar distance to the leaders' convex hull (0 inside) and, given
    the vehicles' hull semi-axes ((M, 2) followers', (L, 2) leaders'), each follower's clearance (the smallest
    signed hull-to-hull distance to any other vehicle: :func:`auv_mujoco.analysis.clearance.clearance_record`)."""
    leaders = arrays["leaders_eta"]
    target = graph.targets(leaders) if len(leaders) else np.zeros_like(arrays["eta"])
    hull = metrics.hull_distance(arrays["eta"][..., :2], leaders[..., :2]) if len(leaders) else np.zeros(
        arrays["eta"].shape[:2]
    )
    out = {"target_eta": target, "hull_distance_m": hull}
    if hull_semi_axes is not None:
        out["clearance_m"] = clearance_record(arrays["eta"], leaders, *hull_semi_axes)
    return out


def containment_error_record(eta: np.ndarray, leaders_eta: np.ndarray, adjacency: np.ndarray,
                             *, chunk: int = 4096) -> np.ndarray:
    """z1 of eq. (58) at every recorded sample, from the true states: (K, M, 3) [m, m, rad], body frame.

    The terms and the sum of controllers.dsc.coordinate_error (:func:`controllers.planar.pose_error_terms`,
    :func:`controllers.planar.edge_sum`) over the in-edges, for a chunk of samples at once: O(K edges).
    """
    k, m = eta.shape[:2]
    out = np.empty((k, m, DOF))
    a = np.asarray(adjacency, dtype=float)
    rows, cols = np.nonzero(a)  # CSR order: each follower's neighbours in node order
    w, rank = a[rows, cols], edge_rank(rows)
    for s0 in range(0, k, chunk):
        e = eta[s0:s0 + chunk]
        nodes = np.concatenate((e, leaders_eta[s0:s0 + chunk]), axis=1)  # (B, N, 3)
        terms = pose_error_terms(e[:, rows, :], nodes[:, cols, :], w)
        out[s0:s0 + chunk] = world_to_body(e[..., 2], edge_sum(rows, terms, m, rank))
    return out


def force_arrays(arrays: dict[str, np.ndarray], fleet: FleetParams) -> dict[str, np.ndarray]:
    """The parts of each vehicle's wrench at every sample, ``force_<part>`` (K, M, 3), body frame [N, N, N m]
    (auv_mujoco.plant.hydrodynamics.wrench_components), from the recorded state, force, disturbance and current."""
    nu, eta = arrays["nu"], arrays["eta"]
    cur = arrays["current_world"]
    nu_c = None
    if np.any(cur):
        per_vehicle = cur if cur.ndim == 3 else cur[:, None, :]
        nu_c = world_to_body(eta[..., 2], np.broadcast_to(per_vehicle, eta.shape).copy())
        nu_c[..., 2] = 0.0
    parts = wrench_components(nu, arrays["tau"], arrays["tau_w"], fleet, nu_c)
    return {f"force_{k}": v for k, v in parts.items()}


def derived_shapes(n_samples: int, n_followers: int, *, z1: bool, forces: bool) -> dict[str, tuple[int, ...]]:
    """The arrays the loop's result computes from the record after the run (the channel's own are
    :func:`auv_mujoco.loop.network_record.network_arrays`), name -> shape: target_eta, hull_distance_m and
    clearance_m (:func:`derived_signals`), z1 from the true states when ``z1`` (a run of per-vehicle laws or over a channel:
    :func:`containment_error_record`), and ``force_<part>`` (:func:`force_arrays`) when ``forces``."""
    k, m = n_samples, n_followers
    shapes: dict[str, tuple[int, ...]] = {}
    if z1:
        shapes["z1"] = (k, m, DOF)
    shapes["target_eta"] = (k, m, DOF)
    shapes["hull_distance_m"] = (k, m)
    shapes["clearance_m"] = (k, m)
    if forces:
        shapes.update({f"force_{part}": (k, m, DOF) for part in WRENCH_COMPONENTS})
    return shapes
