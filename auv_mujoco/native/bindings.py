"""The C views of a plant, a controller and a closed loop: the structs of auv_native.h, filled by field name.

Each binding fills every input field of its struct through the extension's ffi (:func:`fill_struct` refuses a
struct whose fields it does not cover exactly, or an array whose dtype is not the field's C type), and keeps
alive every numpy array the struct points into. The arrays belong to their owners (the plant's input buffers,
the controller's :class:`controllers.dsc.DSCState` and :class:`controllers.dsc.DSCOutputs`, the recorder's
arrays); the owners write them in place only, so the pointers stay valid.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auv_mujoco.native.loader import NativeLibrary
from auv_mujoco.world.current_models import FIELD_IN_C
from controllers.planar import DOF
from controllers.registry import native_kind

OUTPUT_FIELDS: dict[str, frozenset[str]] = {
    "auv_plant": frozenset({"forces_s", "n_calls"}),
    "auv_thrusters": frozenset(),
    "auv_ctrl": frozenset(),
    "auv_channel": frozenset(),
    "auv_grid": frozenset(),
    "auv_loop": frozenset({"status", "bad", "warned", "t_before", "t_control", "t_record", "t_step"}),
}
"""Fields only the C code writes (zero-initialised by ffi.new); every other field is filled by a binding."""

FILLED: dict[str, frozenset[str]] = {}
"""The fields :func:`fill_struct` was given, per struct type (tests/test_native.py checks them)."""

GRID_KIND = FIELD_IN_C["grid"]
"""``auv_loop.field_kind`` of a gridded field (AUV_FIELD_GRID)."""

_C_TYPES = {"double": np.dtype(np.float64), "int": np.dtype(np.int32), "long long": np.dtype(np.int64),
            "unsigned char": np.dtype(np.bool_)}


def mujoco_address(obj: Any) -> int:
    """The address of the C struct behind a MuJoCo binding object (MjModel, MjData)."""
    return int(obj._address)  # noqa: SLF001 - mujoco's bindings expose the struct pointer under this name only


def fill_struct(ffi: Any, ctype: str, values: dict[str, Any], keep: list[Any]) -> Any:
    """A new zeroed ``ctype`` with every input field set by name; numpy arrays are passed as pointers.

    Raises:
        RuntimeError: the fields given are not exactly the struct's fields minus OUTPUT_FIELDS (the binding and
            auv_native.h disagree), or an array does not match its field (dtype, contiguity).
    """
    fields = dict(ffi.typeof(ctype).fields)
    outputs = OUTPUT_FIELDS.get(ctype, frozenset())
    missing = set(fields) - outputs - set(values)
    unknown = set(values) - set(fields)
    clash = set(values) & outputs
    if missing or unknown or clash:
        raise RuntimeError(f"{ctype}: the binding and auv_native.h disagree (not filled: {sorted(missing)}, "
                           f"unknown: {sorted(unknown)}, outputs given: {sorted(clash)})")
    s = ffi.new(f"{ctype} *")
    for name, value in values.items():
        ftype = fields[name].type
        if isinstance(value, np.ndarray):
            want = _C_TYPES.get(ftype.item.cname) if ftype.kind == "pointer" else None
            if want is None or value.dtype != want or not value.flags.c_contiguous:
                raise RuntimeError(f"{ctype}.{name} ({ftype.cname}) cannot point into a "
                                   f"{'contiguous' if value.flags.c_contiguous else 'strided'} {value.dtype} array")
            keep.append(value)
            value = ffi.cast(ftype, value.ctypes.data)
        elif value is None:
            value = ffi.NULL
        setattr(s, name, value)
    FILLED[ctype] = frozenset(values)
    return s


def _f64(a: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


def _i32(a: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.int32))


class PlantBinding:
    """The C view of a plant (auv_plant): its MjData, parameters and the input buffers C reads.

    Args:
        lib: the native core.
        data: the MjData the plant drives.
        qpos_adr, dof_adr: (M, 3) addresses of x, y, yaw in qpos and qvel.
        body: (M,) hull body ids (the callback writes their xfrc_applied).
        fleet: the stacked parameters (mass, rigid, added, d_lin, d_quad; (M, 3) each).
        mj_mass: (M, 3) MuJoCo's own m, m, Izz.
        tau, tau_w: (M, 3) float64 buffers of the held thrust and disturbance, owned by the plant, which writes
            them in place only.
        current: (3,) float64 buffer of the world-frame current, same rule.
        current_each: (M, 3) float64 buffer of each vehicle's world-frame current (a spatial field), same rule.
        thrusters: the plant's ThrusterBank (auv_mujoco.plant.thrusters), or None.
    """

    def __init__(self, lib: NativeLibrary, *, data: Any, qpos_adr: np.ndarray, dof_adr: np.ndarray, body: Any,
                 fleet: Any, mj_mass: np.ndarray, tau: np.ndarray, tau_w: np.ndarray, current: np.ndarray,
                 current_each: np.ndarray, thrusters: Any = None) -> None:
        self.lib = lib
        ffi = lib.ffi
        n = int(np.shape(tau)[0])
        self.scratch = np.zeros(DOF * n)
        self._keep: list[Any] = [data]
        self.thrusters = None if thrusters is None else ThrusterBinding(lib, thrusters)
        self.struct = fill_struct(ffi, "auv_plant", {
            "d": ffi.cast("mjData *", mujoco_address(data)), "math": lib.math, "n": n, "profile": 0,
            "qadr": _i32(qpos_adr), "dadr": _i32(dof_adr), "body": _i32(body), "mass": _f64(fleet.mass), "rigid": _f64(fleet.rigid),
            "added": _f64(fleet.added), "d_lin": _f64(fleet.d_lin), "d_quad": _f64(fleet.d_quad),
            "mj_mass": _f64(mj_mass), "tau": tau, "tau_w": tau_w, "current": current, "has_current": 0,
            "current_each": current_each,
            "scratch": self.scratch, "thrusters": None if self.thrusters is None else self.thrusters.struct,
        }, self._keep)
        self.callback = lib.forces

    def set_current(self, mode: int) -> None:
        """Which current the callback applies: 0 none, 1 the (3,) current buffer, 2 each vehicle's row of the
        (M, 3) current_each buffer."""
        self.struct.has_current = int(mode)

    def set_profile(self, on: bool) -> None:
        """Time the callback (see forces_s)."""
        self.struct.profile = int(on)

    @property
    def forces_s(self) -> float:
        """Wall time spent in the callback while profiling, s."""
        return float(self.struct.forces_s)

    def reset_forces_timer(self) -> None:
        self.struct.forces_s = 0.0

    def activate(self) -> Any:
        """Serve this plant from the callback in this thread; returns the previous plant (for restore)."""
        return self.lib.lib.auv_set_plant(self.struct)

    def restore(self, previous: Any) -> None:
        self.lib.lib.auv_set_plant(previous)


class ThrusterBinding:
    """The C view of a ThrusterBank (auv_thrusters): the same arrays, read and advanced in place."""

    def __init__(self, lib: NativeLibrary, bank: Any) -> None:
        self.lib = lib
        self.bank = b = bank
        self._keep: list[Any] = [bank]
        self.struct = fill_struct(lib.ffi, "auv_thrusters", {
            "m": b.m, "n_max": b.n_max, "count": b.count, "B": b.B, "P": b.P, "lo": b.lo, "hi": b.hi,
            "lag": b.lag, "max_step": b.max_step, "quadratic": b.quadratic, "state": b.state, "thrust": b.thrust,
            "saturated": b.saturated, "tau": b.tau, "t_cmd": b.t_cmd,
        }, self._keep)

    def step(self, tau_cmd: np.ndarray) -> np.ndarray:
        """ThrusterBank.step in C: the achieved force (the bank's tau array)."""
        tau_cmd = _f64(tau_cmd)
        self.lib.lib.auv_thrusters_step(self.struct, self.lib.ffi.from_buffer("double[]", tau_cmd))
        return self.bank.tau


_ACTIVATIONS = {"sigmoid": 0, "tanh": 1, "rbf": 2}


def controller_unsupported(controller: Any) -> str | None:
    """Why the C law cannot stand in for this controller object, or None when it can (the registry says which
    batched laws have a native form: controllers.registry.native_kind)."""
    if native_kind(type(controller)) is None:
        return f"{type(controller).__name__} has no native implementation"
    fm = controller.features
    if fm.config.activation not in _ACTIVATIONS:
        return f"activation {fm.config.activation!r} has no native implementation"
    if fm.n_inputs != 10:
        return "the native law needs the 10-input AUV network"
    return None


class ControllerBinding:
    """Runs a PNDSC/NDSC object's law in C on that object's own state and output arrays (auv_ctrl).

    The hand-over is the controller's :attr:`~controllers.dsc.NeuralDSC.state` (a
    :class:`~controllers.dsc.DSCState`) and :attr:`~controllers.dsc.NeuralDSC.outputs`: the C law reads and
    advances exactly those arrays, in place, as the numpy ``step`` does, so numpy and C steps can be mixed
    and the object always shows the state of the last step, whichever implementation took it.
    """

    def __init__(self, lib: NativeLibrary, controller: Any, adjacency: np.ndarray, n_leaders: int,
                 channel: Any = None) -> None:
        reason = controller_unsupported(controller)
        if reason:
            raise ValueError(reason)
        self.lib = lib
        self.controller = c = controller
        fm, cfg, g = c.features, c.features.config, c.gains
        m, p = c.n_followers, fm.n_features
        if fm.n_inputs - 1 > 64:
            raise ValueError("too many network inputs for the native law")
        a = np.asarray(adjacency, dtype=float)
        if channel is None:
            rows, cols = np.nonzero(a)  # row-major: each row's neighbours in ascending node order (numpy's sum order)
            nb_w, deg = _f64(a[rows, cols]), _f64(a.sum(axis=1))  # d_i exactly as virtual_control computes it
            edge = {"edge_msg": None, "dead_reckon": 0, "t_now": 0.0}
        else:  # the channel's CSR edges; it rewrites weight, degree and held in place (switching, deliveries)
            rows, cols = channel.receiver, channel.sender
            nb_w, deg = channel.weight, channel.degree
            edge = {"edge_msg": channel.held, "dead_reckon": int(channel.spec.hold == "dead_reckoning"), "t_now": 0.0}
        nb_ptr = np.zeros(m + 1, dtype=np.int32)
        np.add.at(nb_ptr, rows + 1, 1)
        st, out = c.state, c.outputs
        self.scratch = np.zeros(lib.lib.auv_ctrl_scratch_len(m, n_leaders, fm.n_inputs, cfg.n_hidden))
        self._keep: list[Any] = [c]
        k1, k2, kappa = (np.asarray(v, dtype=np.float64) for v in (g.k1, g.k2, g.kappa))
        self.struct = fill_struct(lib.ffi, "auv_ctrl", {
            "math": lib.math, "m": m, "n_leaders": n_leaders, "n_in": fm.n_inputs, "n_hidden": cfg.n_hidden,
            "n_feat": p, "activation": _ACTIVATIONS[cfg.activation], "kind": native_kind(type(c)),
            "n_delay": c.n_delay,
            "nb_ptr": np.cumsum(nb_ptr).astype(np.int32), "nb_idx": cols.astype(np.int32),
            "nb_w": nb_w, "deg": deg, **edge,
            "k1": _f64(k1), "k2": _f64(k2), "kappa_k2": _f64(kappa + k2), "M_bar": _f64(c.M_bar),
            "in_scale": _f64(fm.input_scale),
            "V": _f64(fm.V if fm.V is not None else np.zeros((fm.n_inputs, cfg.n_hidden))),
            "centres": _f64(fm.centres if fm.centres is not None else np.zeros((cfg.n_hidden, fm.n_inputs - 1))),
            "Gamma": float(g.Gamma), "k_W": float(g.k_W), "gamma_s": float(g.gamma_s), "dt": float(c.dt_s),
            "bias": float(cfg.bias), "half_a": 0.5 * cfg.sigmoid_a, "rbf_den": 2.0 * cfg.rbf_width**2,
            "W_hat": st.W_hat, "nu_hist": st.nu_hist, "hist_pos": st.hist_pos, "nu_d_state": st.nu_d,
            "nu_hat_state": st.nu_hat, "tau_prev": st.tau_prev,
            "z1": out.z1, "z2": out.z2, "alpha": out.alpha, "nu_d": out.nu_d, "nu_d_dot": out.nu_d_dot,
            "f_hat": out.f_hat, "nu_hat": out.nu_hat, "tau": out.tau, "phi": out.phi,
            "wdot_norm": out.w_hat_dot_norm, "scratch": self.scratch,
        }, self._keep)

    def ensure(self) -> None:
        """Before a native step: the controller must have been reset."""
        if not self.controller.ready:
            raise RuntimeError(f"{type(self.controller).__name__}.step() called before reset()")

    def step(self, eta: np.ndarray, nu: np.ndarray, leader_phi: np.ndarray, leader_phi_dot: np.ndarray) -> np.ndarray:
        """The reference's ``step(eta, nu, Messages(adjacency, eta, nu, phi, phi_dot))``, in C: tau (M, 3)."""
        self.ensure()
        ffi = self.lib.ffi
        eta, nu = _f64(eta), _f64(nu)
        lp, lpd = _f64(leader_phi).reshape(-1, DOF), _f64(leader_phi_dot).reshape(-1, DOF)
        self.lib.lib.auv_ctrl_step(self.struct, *(ffi.from_buffer("double[]", x) for x in (eta, nu, lp, lpd)))
        return self.controller.outputs.tau.copy()


class ChannelBinding:
    """The C view of a Channel (auv_channel): its arrays, read and written in place by auv_channel_step.

    The Channel replaces some arrays when it grows them (Channel.service); :meth:`refresh` then makes the struct
    anew and points the loop at it.
    """

    def __init__(self, lib: NativeLibrary, channel: Any, inbox: list[np.ndarray] | None = None) -> None:
        self.lib, self.channel = lib, channel
        self._inbox = None
        self._keep_inbox: list[Any] = []
        if inbox is not None:
            ffi = lib.ffi
            self._keep_inbox = list(inbox)
            self._inbox = ffi.new("double *[]", [ffi.cast("double *", b.ctypes.data) for b in inbox] or [ffi.NULL])
        self._receiver = _i32(channel.receiver)  # the channel's is intp
        self._seen = -1
        self.struct: Any = None
        self.refresh()

    def refresh(self) -> bool:
        """Make the struct anew if the channel replaced an array since the last call; returns whether it did."""
        ch = self.channel
        if ch.reallocated == self._seen:
            return False
        self._seen = ch.reallocated
        self._keep: list[Any] = [ch, self._inbox, *self._keep_inbox]
        self.struct = fill_struct(self.lib.ffi, "auv_channel", {
            "n_nodes": len(ch.names), "n_edges": ch.n_edges, "receiver": self._receiver,
            "out_ptr": ch.out_ptr, "out_edges": ch.out_edges, "lat_kind": ch.lat_kind, "loss_kind": ch.loss_kind,
            "draws": ch.draws, "lat_value": ch.lat_value, "lat_min": ch.lat_min, "lat_max": ch.lat_max,
            "lat_c": ch.lat_c, "lat_proc": ch.lat_proc, "p": ch.p, "p_gb": ch.p_gb, "p_bg": ch.p_bg,
            "loss_good": ch.loss_good, "loss_bad": ch.loss_bad, "max_range": ch.max_range_m,
            "period": ch.period_s, "jitter": ch.jitter_s, "next_tx": ch.next_tx, "tx_n": ch.tx_n,
            "u_width": ch.u_width, "ut_width": ch.ut_width, "u": ch.u, "ut": ch.ut, "u_pos": ch.u_pos,
            "ut_pos": ch.ut_pos, "bad": ch.bad, "link_up": ch.link_up, "vehicle_up": ch.vehicle_up,
            "quant": ch.quant, "held": ch.held, "sent": ch.sent, "delivered": ch.delivered,
            "pend_cap": ch.pend_cap, "pend_n": ch.pend_n, "pend_min": ch.pend_min, "pend_step": ch.pend_step,
            "pend_msg": ch.pend_msg, "log_cap": ch.log_cap, "log_n": ch.log_n, "log_step": ch.log_step,
            "log_edge": ch.log_edge, "log_sent": ch.log_sent, "inbox": self._inbox, "dt": ch.dt_s,
        }, self._keep)
        return True

    def ready(self, k: int) -> bool:
        return not self.lib.lib.auv_channel_ready(self.struct, k)

    def step(self, k: int, node: np.ndarray) -> None:
        """Channel.process's broadcasts and arrivals at step k in C (no event or switch may fall on k)."""
        if not self.ready(k):
            self.channel.service()
            self.refresh()
            if not self.ready(k):
                raise RuntimeError(f"the native channel still has no room for step {k} after Channel.service()")
        node = _f64(node)
        self.lib.lib.auv_channel_step(self.struct, k, self.lib.ffi.from_buffer("double[]", node))


class GridBinding:
    """The C view of a GridField (auv_grid): the file's axes and the window the field holds, made anew after the
    field reads another (its ``reads`` count moved)."""

    def __init__(self, lib: NativeLibrary, field: Any) -> None:
        from auv_mujoco.world.current_grid import OUT_OF_GRID

        self.lib, self.field = lib, field
        self._policy = OUT_OF_GRID.index(field.policy)
        self._axes = (_f64(field.t_s), _f64(field.x_m), _f64(field.y_m))
        self._seen = -1
        self.struct: Any = None
        self.refresh()

    def refresh(self) -> bool:
        """Make the struct anew if the field has read a window since the last call; returns whether it did."""
        field = self.field
        if field.reads == self._seen:
            return False
        self._seen = field.reads
        w0, wu, wv, (x0, x1, y0, y1) = field.window
        ts, xs, ys = self._axes
        self._keep: list[Any] = [field]
        self.struct = fill_struct(self.lib.ffi, "auv_grid", {
            "policy": self._policy, "n_t": ts.size, "nx": xs.size, "ny": ys.size, "t_s": ts, "x_m": xs, "y_m": ys,
            "w0": w0, "ns": wu.shape[0] if wu.ndim == 3 else 0, "x0": x0, "x1": x1, "y0": y0, "y1": y1,
            "wu": _f64(wu), "wv": _f64(wv),
        }, self._keep)
        return True

    def velocity_world(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float) -> np.ndarray | None:
        """auv_grid_eval on the window held: V (M, 3), or None where C hands the evaluation to Python."""
        ffi = self.lib.ffi
        x, y = _f64(x_m), _f64(y_m)
        out = np.zeros((x.size, DOF))
        status = self.lib.lib.auv_grid_eval(self.struct, ffi.from_buffer("double[]", x),
                                            ffi.from_buffer("double[]", y), float(t_s), x.size,
                                            ffi.from_buffer("double[]", out))
        return None if status else out


RECORDED = {"r_t": "t_s", "r_eta": "eta", "r_nu": "nu", "r_tau": "tau", "r_tau_w": "tau_w", "r_f": "f",
            "r_f_hat": "f_hat", "r_z1": "z1", "r_z2": "z2", "r_nu_d": "nu_d", "r_nu_hat": "nu_hat",
            "r_wnorm": "w_hat_dot_norm", "r_leaders_eta": "leaders_eta", "r_leaders_eta_dot": "leaders_eta_dot",
            "r_current": "current_world"}
"""auv_loop's recorder pointers -> the recorder's array names (trajectory.npz)."""

RECORDED_THRUSTERS = {"r_tau_cmd": "tau_cmd", "r_thrust": "thrust_N", "r_sat": "thrust_saturated"}
"""The recorder pointers that exist only with thrusters (NULL otherwise)."""


class LoopBinding:
    """The C loop around a started ClosedLoop (auv_loop): plant, law, leaders' window, disturbance block, recorder."""

    def __init__(self, lib: NativeLibrary, loop: Any, *, max_block: int) -> None:
        plant = loop.plant
        if plant.native_binding is None:
            raise ValueError("the plant has no native binding")
        ffi = lib.ffi
        sc = loop.scenario
        m, nl = plant.n, len(sc.leaders)
        self.lib = lib
        self._measure, self._finish = lib.lib.auv_loop_measure, lib.lib.auv_loop_finish
        self._tau_src: np.ndarray | None = None  # the array self._tau_ptr views (finish)
        self._tau_ptr: Any = None
        # the batched DSC law runs in C; per-vehicle laws (loop.laws) run in Python between measure() and finish()
        self.ctrl = None if loop.laws is not None else ControllerBinding(lib, loop.controller, loop.graph.adjacency,
                                                                          nl, channel=loop.channel)
        self.plant = plant.native_binding
        self.max_block = int(max_block)
        self.tau_w_seq = np.zeros((self.max_block, m, DOF))
        self.current_seq = np.zeros((self.max_block, DOF)) if loop.current is not None else None
        field = loop.current_field  # a spatial field the C core evaluates (stages.runs_in_c), or None
        self.field_p = np.zeros(1) if field is None else _f64(field.c_params)
        self.field_scratch = np.zeros(4 * m)
        self.grid = None if field is None or field.c_kind != GRID_KIND else GridBinding(lib, field)
        self._inputs, self._dt_s = loop.inputs, float(loop.dt_s)  # Python's evaluation of a grid step (status 4)
        self.eta, self.nu, self.tau_law, self.tau_applied = (np.zeros((m, DOF)) for _ in range(4))
        self.scratch = np.zeros(DOF * m)
        rec = loop.recorder.arrays
        table = loop.leaders  # the window of the leaders' table; ClosedLoop moves it and sets k_base
        if table.capacity < self.max_block:
            raise ValueError(f"the leaders' window ({table.capacity} steps) is shorter than a block ({max_block})")
        self._keep: list[Any] = [plant.model, plant.data, self.plant, self.ctrl]
        fan = loop.fanout
        self.node = np.zeros((m + nl) * 13)  # every node's broadcast (and scratch), for the inboxes or the channel
        self.chan = None
        if loop.channel is not None:  # the channel runs in C, in the blocks of steps between events and switches
            self.chan = ChannelBinding(lib, loop.channel, None if fan is None else fan.edge_buffers())
        if fan is not None and loop.channel is not None:  # own buffers only: the channel writes the inboxes
            own = fan.own_buffers()
            self._keep += own
            own_ptr = ffi.new("double *[]", [ffi.cast("double *", b.ctypes.data) for b in own])
            self._keep.append(own_ptr)
            fanout = {"n_edges": 0, "edge_src": None, "own_buf": own_ptr, "edge_buf": ffi.NULL, "node": self.node}
        elif fan is not None:  # the ideal channel's buffers, filled by auv_loop_measure
            own, edges = fan.own_buffers(), fan.edge_buffers()
            self._keep += [*own, *edges]
            own_ptr = ffi.new("double *[]", [ffi.cast("double *", b.ctypes.data) for b in own])
            edge_ptr = ffi.new("double *[]", [ffi.cast("double *", b.ctypes.data) for b in edges] or [ffi.NULL])
            self._keep += [own_ptr, edge_ptr]
            fanout = {"n_edges": len(edges), "edge_src": _i32(fan.edge_sources()), "own_buf": own_ptr,
                      "edge_buf": edge_ptr, "node": self.node}
        else:
            fanout = {"n_edges": 0, "edge_src": None, "own_buf": ffi.NULL, "edge_buf": ffi.NULL, "node": self.node}
        self.struct = fill_struct(ffi, "auv_loop", {
            "m": ffi.cast("mjModel *", mujoco_address(plant.model)),
            "d": ffi.cast("mjData *", mujoco_address(plant.data)),
            "mj_step": ffi.cast("auv_mj_step_fn", lib.mujoco.mj_step),
            "mjcb_control": ffi.cast("mjfGeneric *", lib.mujoco.mjcb_control),
            "plant": self.plant.struct, "ctrl": self.ctrl.struct if self.ctrl is not None else ffi.NULL,
            "math": lib.math,
            "n": m, "n_leaders": nl, "substeps": sc.simulation.substeps, "every": loop.recorder.every,
            "mocap": _i32(plant.scene.leader_mocap).reshape(-1),
            "phi_tab": table.phi, "phi_dot_tab": table.phi_dot, "t_tab": table.t, "k_base": table.k_base,
            "mass_nominal": _f64(loop.mass_nominal),
            "tau_w_seq": self.tau_w_seq, "current_seq": self.current_seq, "seq_k0": 0,
            "field_kind": 0 if field is None else int(field.c_kind), "field_p": self.field_p,
            "field_dt": float(loop.dt_s), "field_scratch": self.field_scratch,
            "grid": self.grid.struct if self.grid is not None else ffi.NULL,
            **{field: rec.get(name) for field, name in RECORDED.items()}, **fanout,
            **{field: rec.get(name) for field, name in RECORDED_THRUSTERS.items()},
            "rec_count": loop.recorder.count, "eta": self.eta, "nu": self.nu, "tau_law": self.tau_law,
            "scratch": self.scratch, "k_done": loop.k,
            "chan": self.chan.struct if self.chan is not None else ffi.NULL, "chan_skip": -1,
        }, self._keep)

    # thin wrappers (the caller installs the callback)
    def control(self, k: int) -> None:
        self.ctrl.ensure()
        self.lib.lib.auv_loop_control(self.struct, k)

    def service_channel(self) -> None:
        """Room for the channel's next step (Channel.service), the loop pointed at its struct if it was remade."""
        self.chan.channel.service()
        if self.chan.refresh():
            self.struct.chan = self.chan.struct

    def skip_channel(self, k: int) -> None:
        """Python runs the channel's step k (an event or a topology switch falls on it, or a hook is used)."""
        self.struct.chan_skip = k

    def measure(self, k: int) -> None:
        """Leaders, measurement, the channel's step k and the per-vehicle laws' inboxes at step k (no law runs)."""
        if self._measure(self.struct, k) == 3:
            self.service_channel()
            if self._measure(self.struct, k) == 3:
                raise RuntimeError(f"the native channel still has no room for step {k} after Channel.service()")

    def finish(self, k: int, tau: np.ndarray) -> int:
        """Record step k and step the plant with the laws' command tau (M, 3); 0, or the C loop's failure code.

        The C view of a float64, C-ordered tau is kept while the same array comes back (the per-vehicle laws'
        command buffer, passed every step), so a step does not pay for making it again."""
        if tau is not self._tau_src:
            src = tau
            tau = _f64(tau)
            self._tau_ptr = self.lib.ffi.from_buffer("double[]", tau)
            self._tau_src = src if tau is src else None
        status = int(self._finish(self.struct, k, self._tau_ptr))
        if status == 4:
            self.grid_service()
            return 0
        return status

    def grid_service(self) -> None:
        """Status 4: step k_done - 1 is done and Python evaluates the grid at step k_done, at every vehicle's new
        position (reading the window it needs, or raising the out_of_grid error); C is then pointed at the
        window held."""
        self._inputs.evaluate_field(int(self.struct.k_done) * self._dt_s)
        if self.grid.refresh():
            self.struct.grid = self.grid.struct

    def run(self, k0: int, k1: int) -> int:
        if self.ctrl is None:
            raise RuntimeError("LoopBinding.run: per-vehicle laws run step by step (measure, laws, finish)")
        self.ctrl.ensure()
        stuck = -1
        while True:
            status = int(self.lib.lib.auv_loop_run(self.struct, k0, k1))
            if status == 4:  # the grid needs another window (or an error is due): Python evaluates it, C goes on
                self.grid_service()
                k0 = int(self.struct.k_done)
                if k0 >= k1:
                    return 0
                continue
            if status != 3:
                return status
            k0 = int(self.struct.k_done)  # the channel had no room for step k0: make it, go on from there
            if k0 == stuck:
                raise RuntimeError(f"the native channel still has no room for step {k0} after Channel.service()")
            stuck = k0
            self.service_channel()

    def timings(self) -> dict[str, float]:
        s = self.struct
        return {"controller": float(s.t_control), "recording": float(s.t_record), "plant": float(s.t_step)}
