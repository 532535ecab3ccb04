"""Distributed neural dynamic-surface containment control: the part PNDSC and NDSC share (eqs. 58-63).

Every follower i = 0..M-1 runs, with a_ij its in-neighbour weights (followers j, leaders l) and
d_i = sum of row i of the adjacency matrix (docs/equations.md, The containment law):

    z1_i     = R(psi_i)^T [ sum_j a_ij (eta_i - eta_j) + sum_l a_il (eta_i - phi_l) ]          (58)
    alpha_i  = (1/d_i) { -k1 z1_i + sum_j a_ij R(psi_i)^T R(psi_j) nu_j
                                  + sum_l a_il R(psi_i)^T phi_dot_l }                          (60')
    nu_d_dot = (alpha - nu_d) / gamma                                                          (61)
    z2       = nu - nu_d                                                                       (62)
    tau      = -k2 z2 + Mbar nu_d_dot + What^T phi(xi)                                         (63)

with the yaw entry of every pose difference wrapped to (-pi, pi] before summing. The laws differ only in
how What adapts (:mod:`controllers.pndsc`: predictor eqs. 64-65; :mod:`controllers.ndsc`: tracking
error). Everything is vectorised over the followers (arrays of shape (M, 3)); the neighbour sums
run over the in-edges (``a_ij != 0``) only, so row i uses only its in-neighbours' broadcasts (distributed by
construction; :func:`controllers.planar.edge_sum`, the one kernel of these sums).

This module never imports mujoco or auv_mujoco: it maps measurements and messages to commands.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from controllers.gains import GainError, Gains, InitialState, NeuralConfig
from controllers.messages import MSG_ETA_DOT_SLICE, MSG_ETA_SLICE, MessageError, Messages
from controllers.neural import FeatureMap, build_xi
from controllers.planar import DOF, body_to_world, edge_sum, pose_error_terms, world_to_body, wrap_angle
from controllers.sums import sum_from_zero

__all__ = [
    "DSCOutputs",
    "DSCState",
    "NeuralDSC",
    "body_to_world",
    "coordinate_error",
    "virtual_control",
    "world_to_body",
    "wrap_angle",
]


def _edges(adjacency: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The in-edges of the adjacency matrix, CSR order: receiver i, sender j (node order), weight a_ij != 0.

    Only these pairs are read, so row i's result does not depend on data of nodes that are not in-neighbours
    of i (not even on non-finite values)."""
    rows, cols = np.nonzero(adjacency)
    return rows, cols, adjacency[rows, cols]


def _check_state(name: str, value: np.ndarray, m: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (m, DOF):
        raise MessageError(f"{name}: expected shape ({m}, {DOF}), got {arr.shape}")
    return arr


def coordinate_error(eta: np.ndarray, messages: Messages) -> np.ndarray:
    """Distributed containment error z1 of eq. (58), in each follower's body frame.

    Args:
        eta: (M, 3) the followers' own measured poses [x, y, psi] (world; m, m, rad).
        messages: what the followers receive (neighbour poses).

    Returns:
        (M, 3) z1 [m, m, rad]; yaw differences are wrapped to (-pi, pi] before they are summed.
    """
    m = messages.n_receivers
    eta = _check_state("eta", eta, m)
    rows, cols, w = _edges(messages.adjacency)
    if messages.held is None:
        nodes = np.concatenate((messages.follower_eta, messages.leader_phi), axis=0)  # (N, 3)
        sender = nodes[cols]
    else:
        sender = messages.held[rows, cols, MSG_ETA_SLICE]  # what each receiver holds
    terms = pose_error_terms(eta[rows], sender, w)  # a_ij (eta_i - eta_j), yaw wrapped
    return world_to_body(eta[:, 2], edge_sum(rows, terms, m))


def virtual_control(z1: np.ndarray, eta: np.ndarray, messages: Messages, k1: np.ndarray) -> np.ndarray:
    """Virtual velocity alpha of eq. (60'), body frame.

    Uses ``sum_j a_ij R_i^T R_j nu_j = R_i^T sum_j a_ij (R_j nu_j)``: the neighbours' world-frame rates.

    Args:
        z1: (M, 3) eq. (58) error.
        eta: (M, 3) own poses (only psi_i is used).
        messages: neighbour body velocities and leader rates.
        k1: (3,) per-axis gain [1/s].

    Returns:
        (M, 3) alpha [m/s, m/s, rad/s].

    Raises:
        MessageError: a follower has no in-neighbour (d_i = 0), which breaks Assumption 1.
    """
    a = messages.adjacency
    d = a.sum(axis=1)
    if np.any(d <= 0.0):
        i = int(np.flatnonzero(d <= 0.0)[0])
        raise MessageError(
            f"messages.adjacency: follower {i} has no in-neighbour (d_{i} = 0); Assumption 1 needs a "
            "directed path from a leader to every follower"
        )
    rows, cols, w = _edges(a)
    if messages.held is None:
        rates = np.concatenate(
            (body_to_world(messages.follower_eta[:, 2], messages.follower_nu), messages.leader_phi_dot), axis=0
        )  # (N, 3) world-frame rates of every node
        rate = rates[cols]
    else:
        rate = messages.held[rows, cols, MSG_ETA_DOT_SLICE]
    feed = world_to_body(np.asarray(eta, dtype=float)[:, 2], edge_sum(rows, w[:, None] * rate, a.shape[0]))
    return (-np.asarray(k1) * z1 + feed) / d[:, None]


@dataclass(frozen=True, eq=False)
class DSCState:
    """The internal state of a neural DSC law, advanced by forward Euler at every step (M followers).

    The arrays are allocated once by the controller and only ever written in place, by its numpy
    :meth:`NeuralDSC.step` and :meth:`NeuralDSC.reset` or by an implementation that steps the same law
    elsewhere (``auv_mujoco.native.ControllerBinding`` points its C law at these very arrays): this object is
    the hand-over between the two, so whichever takes a step, the other continues from it.

    Attributes:
        W_hat: (M, s+1, 3) network weights.
        nu_hist: (n_delay + 1, M, 3) ring buffer of nu over the last n_delay steps.
        hist_pos: (1,) int64, the slot of nu_hist the next step writes.
        nu_d: (M, 3) filter state of eq. (61) (the next step's nu_d).
        nu_hat: (M, 3) predictor state of eq. (64) (NaN for NDSC).
        tau_prev: (M, 3) the previous step's command (an input of the network).
    """

    W_hat: np.ndarray
    nu_hist: np.ndarray
    hist_pos: np.ndarray
    nu_d: np.ndarray
    nu_hat: np.ndarray
    tau_prev: np.ndarray

    @classmethod
    def zeros(cls, m: int, n_features: int, n_delay: int) -> DSCState:
        return cls(W_hat=np.zeros((m, n_features, DOF)), nu_hist=np.zeros((n_delay + 1, m, DOF)),
                   hist_pos=np.zeros(1, dtype=np.int64), nu_d=np.zeros((m, DOF)),
                   nu_hat=np.full((m, DOF), np.nan), tau_prev=np.zeros((m, DOF)))


@dataclass(frozen=True, eq=False)
class DSCOutputs:
    """This step's values of a neural DSC law, overwritten in place at every step (NaN before the first).

    Attributes (M, 3) unless said: z1, z2, alpha, nu_d, nu_d_dot, f_hat (What^T phi), nu_hat (the predictor
    state used in this step), tau; phi (M, s+1); w_hat_dot_norm (M,).
    """

    z1: np.ndarray
    z2: np.ndarray
    alpha: np.ndarray
    nu_d: np.ndarray
    nu_d_dot: np.ndarray
    f_hat: np.ndarray
    nu_hat: np.ndarray
    tau: np.ndarray
    phi: np.ndarray
    w_hat_dot_norm: np.ndarray

    @classmethod
    def nan(cls, m: int, n_features: int) -> DSCOutputs:
        return cls(**{name: np.full((m, DOF), np.nan) for name in ("z1", "z2", "alpha", "nu_d", "nu_d_dot", "f_hat",
                                                                  "nu_hat", "tau")},
                   phi=np.full((m, n_features), np.nan), w_hat_dot_norm=np.full(m, np.nan))


class NeuralDSC(ABC):
    """Shared machinery of the neural DSC containment laws (eqs. 58-63), vectorised over M followers.

    Subclasses implement :meth:`_adapt` (the weight update and, for PNDSC, the predictor).

    Args:
        gains: the law's gains (same for every follower).
        neural: the network configuration.
        M_bar: (M, 3) nominal inertia diagonal [kg, kg, kg m^2] the controller believes (eq. 5).
        dt_s: control period [s]; the internal states are advanced by forward Euler over it. Must be
            < 2 gamma_s (else the Euler step of the filter (61) is unstable).
        n_followers: M.
        initial: the initial states at t = 0 (:class:`controllers.gains.InitialState`; default: the shipped
            choices nu_d(0) = alpha(0), nuhat(0) = nu(0), What(0) = 0).

    Attributes (after :meth:`step`, the values of that step; shape (M, 3) unless said; the arrays of
    :attr:`outputs`, overwritten in place by the next step, so copy what you keep; they cannot be rebound):
        z1, z2, alpha, nu_d, nu_d_dot, f_hat (= What^T phi, the network output [N, N, N m]),
        w_hat_dot_norm ((M,) Frobenius norm of What_dot), nu_hat, tau [N, N, N m], phi ((M, s+1)).
        W_hat: (M, s+1, 3) the current weights (already advanced to the next step; :attr:`state`).
        n_delay: t_d_s rounded to whole control periods.
        state, outputs: the :class:`DSCState` and :class:`DSCOutputs` the law advances in place (the hand-over
            to another implementation of the same law, e.g. ``auv_mujoco.native.ControllerBinding``).
    """

    def __init__(
        self, *, gains: Gains, neural: NeuralConfig, M_bar: np.ndarray, dt_s: float, n_followers: int,
        initial: InitialState | None = None,
    ) -> None:
        if not isinstance(gains, Gains):
            raise GainError(f"gains: expected a Gains instance, got {type(gains).__name__}")
        if not isinstance(neural, NeuralConfig):
            raise GainError(f"neural: expected a NeuralConfig instance, got {type(neural).__name__}")
        initial = InitialState() if initial is None else initial
        if not isinstance(initial, InitialState):
            raise GainError(f"initial: expected an InitialState instance, got {type(initial).__name__}")
        if isinstance(n_followers, bool) or not isinstance(n_followers, int) or n_followers < 1:
            raise GainError(f"n_followers: must be an integer >= 1, got {n_followers!r}")
        if (
            isinstance(dt_s, bool)
            or not isinstance(dt_s, int | float)
            or not math.isfinite(dt_s)
            or dt_s <= 0
        ):
            raise GainError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        if dt_s >= 2.0 * gains.gamma_s:
            raise GainError(
                f"dt_s: must be < 2 * gains.gamma_s = {2.0 * gains.gamma_s} s for a stable Euler step of the "
                f"filter (61), got {dt_s}"
            )
        mb = np.array(M_bar, dtype=float)
        if mb.shape == (DOF,):
            mb = np.tile(mb, (n_followers, 1))
        if mb.shape != (n_followers, DOF):
            raise GainError(f"M_bar: expected shape ({n_followers}, {DOF}), got {mb.shape}")
        if not np.all(np.isfinite(mb)) or not np.all(mb > 0.0):
            raise GainError(f"M_bar: nominal inertias must be finite and > 0, got {mb.tolist()}")
        self.gains = gains
        self.neural = neural
        self.initial = initial
        self.M_bar = mb
        self.dt_s = float(dt_s)
        self.n_followers = n_followers
        self.features = FeatureMap(neural)
        self.n_delay = int(round(neural.t_d_s / self.dt_s))
        self._k1 = np.asarray(gains.k1)
        self._k2 = np.asarray(gains.k2)
        self._kappa = np.asarray(gains.kappa)
        self._state = DSCState.zeros(n_followers, self.features.n_features, self.n_delay)
        self._outputs = DSCOutputs.nan(n_followers, self.features.n_features)
        self._ready = False

    @property
    def state(self) -> DSCState:
        """The internal state (arrays written in place only; see :class:`DSCState`)."""
        return self._state

    @property
    def outputs(self) -> DSCOutputs:
        """This step's values (arrays written in place only; see :class:`DSCOutputs`)."""
        return self._outputs

    @property
    def ready(self) -> bool:
        """True once :meth:`reset` has initialised the state (a step needs it)."""
        return self._ready

    @property
    def W_hat(self) -> np.ndarray:
        return self._state.W_hat

    z1 = property(lambda self: self._outputs.z1, doc="(M, 3) eq. (58) error of the last step.")
    z2 = property(lambda self: self._outputs.z2, doc="(M, 3) eq. (62) error of the last step.")
    alpha = property(lambda self: self._outputs.alpha, doc="(M, 3) eq. (60') virtual control of the last step.")
    nu_d = property(lambda self: self._outputs.nu_d, doc="(M, 3) filtered virtual control used in the last step.")
    nu_d_dot = property(lambda self: self._outputs.nu_d_dot, doc="(M, 3) eq. (61) of the last step.")
    f_hat = property(lambda self: self._outputs.f_hat, doc="(M, 3) network output What^T phi of the last step.")
    nu_hat = property(lambda self: self._outputs.nu_hat, doc="(M, 3) predictor state used in the last step.")
    tau = property(lambda self: self._outputs.tau, doc="(M, 3) eq. (63) command of the last step.")
    phi = property(lambda self: self._outputs.phi, doc="(M, s+1) network features of the last step.")
    w_hat_dot_norm = property(lambda self: self._outputs.w_hat_dot_norm,
                              doc="(M,) Frobenius norm of What_dot in the last step.")

    def reset(self, eta: np.ndarray, nu: np.ndarray, messages: Messages) -> None:
        """Initialise the internal states at t = 0, as :attr:`initial` says (**reconstructed** choices).

        Shipped defaults: nuhat(0) = nu(0) (Remark 2: no initial prediction error, hence no learning kick);
        What(0) = 0; nu_d(0) = alpha(0) (the paper does not say; this avoids an initial kick Mbar nu_d_dot of
        the filter (61)). Alternatives: nu_d(0) = 0, nuhat(0) = 0, What(0) with i.i.d. normal entries
        (std ``weights_std``, drawn from ``weights_seed``; the same draw whatever the law). Always: the nu
        history is filled with nu(0), so that nu(t - t_d) = nu(0) for t < t_d; tau(-dt) = 0. These arrays are
        the hand-over to a native step (``auv_mujoco.native.ControllerBinding``), which starts from them.

        Args:
            eta: (M, 3) own poses [m, m, rad].
            nu: (M, 3) own body velocities [m/s, m/s, rad/s].
            messages: the messages at t = 0.
        """
        m = self.n_followers
        self._check_messages(messages)
        eta = _check_state("eta", eta, m)
        nu = _check_state("nu", nu, m)
        z1 = coordinate_error(eta, messages)
        st = self._state
        ini = self.initial
        st.nu_d[...] = virtual_control(z1, eta, messages, self._k1) if ini.nu_d == "alpha" else 0.0
        st.nu_hat[...] = nu if ini.nu_hat == "nu" else 0.0
        if ini.weights == "random":
            rng = np.random.default_rng(ini.weights_seed)
            st.W_hat[...] = rng.normal(0.0, ini.weights_std, st.W_hat.shape)
        else:
            st.W_hat[...] = 0.0
        st.nu_hist[...] = nu
        st.hist_pos[0] = 0
        st.tau_prev[...] = 0.0
        self._ready = True

    def step(self, eta: np.ndarray, nu: np.ndarray, messages: Messages) -> np.ndarray:
        """One control period dt_s: return tau, then advance the internal states by forward Euler.

        Args:
            eta: (M, 3) own measured poses [x, y, psi] (world; m, m, rad).
            nu: (M, 3) own measured body velocities [u, v, r] (m/s, m/s, rad/s).
            messages: what the followers receive this step.

        Returns:
            (M, 3) tau, body frame [N, N, N m] (eq. 63). A fresh array (safe to keep).
        """
        if not self._ready:
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")
        m = self.n_followers
        self._check_messages(messages)
        eta = _check_state("eta", eta, m)
        nu = _check_state("nu", nu, m)
        g = self.gains

        st, out = self._state, self._outputs
        z1 = coordinate_error(eta, messages)  # (58)
        alpha = virtual_control(z1, eta, messages, self._k1)  # (60')
        nu_d = st.nu_d.copy()
        nu_d_dot = (alpha - nu_d) / g.gamma_s  # (61)
        z2 = nu - nu_d  # (62)

        # nu(t - t_d): the ring buffer holds the last n_delay + 1 samples; write now, read the oldest.
        pos = st.hist_pos[0].item()
        st.nu_hist[pos] = nu
        nu_delayed = st.nu_hist[(pos + 1) % (self.n_delay + 1)]
        xi = build_xi(nu, nu_delayed, st.tau_prev)  # tau of the previous step: algebraic loop
        phi = self.features(xi)  # (M, s+1)
        f_hat = sum_from_zero(phi[:, :, None] * st.W_hat, axis=1)  # What^T phi
        tau = -self._k2 * z2 + self.M_bar * nu_d_dot + f_hat  # (63)

        w_hat_dot, nu_hat_dot = self._adapt(phi=phi, f_hat=f_hat, tau=tau, nu=nu, z2=z2)

        out.z1[...], out.z2[...], out.alpha[...] = z1, z2, alpha
        out.nu_d[...], out.nu_d_dot[...] = nu_d, nu_d_dot
        out.f_hat[...], out.tau[...], out.phi[...] = f_hat, tau, phi
        out.nu_hat[...] = st.nu_hat
        out.w_hat_dot_norm[...] = np.sqrt(sum_from_zero((w_hat_dot**2).reshape(len(w_hat_dot), -1), axis=1))

        dt = self.dt_s  # forward Euler
        st.nu_d[...] = nu_d + dt * nu_d_dot
        st.W_hat[...] = st.W_hat + dt * w_hat_dot
        if nu_hat_dot is not None:
            st.nu_hat[...] = st.nu_hat + dt * nu_hat_dot
        st.tau_prev[...] = tau
        st.hist_pos[0] = (pos + 1) % (self.n_delay + 1)
        return tau.copy()

    def _check_messages(self, messages: Messages) -> None:
        if not isinstance(messages, Messages):
            raise MessageError(f"messages: expected a Messages instance, got {type(messages).__name__}")
        if messages.n_receivers != self.n_followers:
            raise MessageError(
                f"messages.follower_eta: controller built for {self.n_followers} followers, "
                f"messages carry {messages.n_receivers}"
            )

    @abstractmethod
    def _adapt(
        self, *, phi: np.ndarray, f_hat: np.ndarray, tau: np.ndarray, nu: np.ndarray, z2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return (What_dot (M, s+1, 3), nuhat_dot (M, 3) or None) for this step."""
