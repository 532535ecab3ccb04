"""The followers' laws of a scenario: one per-vehicle Law each, or the batched fleet law when they allow it.

When every follower runs the same built-in neural DSC law (pndsc or ndsc) with the same gains, network and
initial states, the loop batches them into one vectorised :class:`controllers.dsc.NeuralDSC` (which the native
core runs in C): the per-vehicle objects would compute the same numbers (tests/test_laws.py), slower. Any
other fleet (a user law, another baseline, a mixed fleet) runs one :class:`controllers.interface.Law` object
per follower, each fed by :class:`auv_mujoco.loop.fanout.Fanout` with its own measurement and inbox only.
"""

from __future__ import annotations

import dataclasses
import traceback
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from auv_mujoco.errors import ConfigError, LawRuntimeError
from auv_mujoco.plant.hulls import hull_half_length_m
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.world.graph import Graph
from controllers.dsc import NeuralDSC
from controllers.dsc_law import DSC_SIGNALS, DSCLaw, DSCParams
from controllers.gains import GainError
from controllers.interface import Law, LawContext, LawError, Signal, VehicleModel
from controllers.registry import make_params, resolve
from controllers.safety import SafeLaw

__all__ = ["RESERVED", "build_laws", "fleet_law", "law_failure", "law_signals"]

RESERVED = frozenset({"t_s", "eta", "nu", "tau", "tau_w", "f", "z1", "leaders_eta", "leaders_eta_dot",
                      "current_world", "target_eta", "hull_distance_m", "clearance_m"})
"""The testbed's own arrays of trajectory.npz: a law cannot declare a signal with one of these names."""


def _base_dir(sc: Scenario) -> Path | None:
    return Path(sc.source).parent if sc.source and Path(sc.source).is_file() else None


def fleet_law(sc: Scenario, mass_nominal: np.ndarray, dt_s: float) -> NeuralDSC | None:
    """The vectorised law of the whole fleet, or None when the followers need per-vehicle objects."""
    specs = [sc.controller_of(i) for i in range(len(sc.followers))]
    first = specs[0]
    if any(s.safety is not None for s in specs):  # the filter wraps per-vehicle laws (controllers.safety)
        return None
    if any(s.kind != first.kind or s.gains != first.gains or s.neural != first.neural or s.initial != first.initial
           for s in specs):
        return None
    try:
        cls = resolve(first.kind, base_dir=_base_dir(sc))
    except LawError as e:
        raise ConfigError(str(e)) from None
    if not issubclass(cls, DSCLaw) or not cls.batchable:
        return None
    try:
        return cls.fleet_class(gains=first.gains, neural=first.neural, M_bar=mass_nominal, dt_s=dt_s,
                               n_followers=len(sc.followers), initial=first.initial)
    except GainError as e:
        raise ConfigError(str(e)) from e


def build_laws(sc: Scenario, graph: Graph, mass_nominal: np.ndarray, dt_s: float,
               edges: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> list[Law]:
    """One Law object per follower, from its controller spec and its own row of the graph (or of a channel's
    edges (receiver, sender, weight), the inbox order then)."""
    names, m = graph.node_names, graph.n_followers
    if edges is None:
        a = np.asarray(graph.adjacency, dtype=float)
    else:
        a = np.zeros((m, len(names)))
        a[edges[0], edges[1]] = np.where(edges[2] > 0, edges[2], 0.0)
        support = np.zeros_like(a, dtype=bool)
        support[edges[0], edges[1]] = True
    laws: list[Law] = []
    for i, f in enumerate(sc.followers):
        spec = sc.controller_of(i)
        key = "controller" if f.controller is None else f"followers[{i}].controller"
        try:
            cls = resolve(spec.kind, base_dir=_base_dir(sc), key=f"{key}.kind")
            if issubclass(cls, DSCLaw):
                extra = make_params(cls, spec.params, key=f"{key}.params", params_cls=cls.Extra)
                params = DSCParams(spec.gains, spec.neural, spec.initial,
                                   extra=extra if dataclasses.fields(cls.Extra) else None, hold=sc.network.hold)
            else:
                params = make_params(cls, spec.params, key=f"{key}.params")
        except LawError as e:
            raise ConfigError(str(e)) from None
        js = np.flatnonzero(a[i]) if edges is None else np.flatnonzero(support[i])
        v = f.vehicle
        ctx = LawContext(
            name=f.name, dt_s=dt_s, M_bar=tuple(float(x) for x in mass_nominal[i]),
            vehicle=VehicleModel(mass=(v.m11_kg, v.m22_kg, v.m33_kgm2), d_lin=tuple(v.d_lin),
                                 d_quad=tuple(v.d_quad)),
            neighbours=tuple(names[j] for j in js), weights=tuple(float(a[i, j]) for j in js),
            leaders=tuple(bool(j >= m) for j in js), seed=sc.simulation.seed)
        try:
            law = cls(params, ctx)
            laws.append(law if spec.safety is None else SafeLaw(law, spec.safety, hull_half_length_m(v)))
        except (LawError, GainError, ValueError) as e:
            raise ConfigError(f"{key}: {cls.__name__}: {e}") from None
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # the user's constructor (SystemExit too): report it with its traceback
            raise LawRuntimeError(law_failure(f.name, "building the law", e), follower=f.name, t_s=0.0) from e
    return laws


def law_signals(laws: Sequence[Law]) -> dict[str, Signal]:
    """The union of the laws' declared signals (same name => same shape and unit), checked.

    Raises:
        ConfigError: a reserved name, or two laws declaring one name differently.
    """
    out: dict[str, Signal] = {}
    for law in laws:
        for s in law.signals:
            if not isinstance(s, Signal):
                raise ConfigError(f"{type(law).__name__}.signals: expected Signal objects, got {type(s).__name__}")
            if s.name in RESERVED:
                raise ConfigError(f"{type(law).__name__}.signals: {s.name!r} is one of the testbed's own arrays")
            have = out.get(s.name)
            if have is not None and (have.shape != s.shape or have.unit != s.unit):
                raise ConfigError(f"{type(law).__name__}.signals: {s.name!r} is declared by another law with shape "
                                  f"{have.shape} [{have.unit}], here {s.shape} [{s.unit}]")
            out.setdefault(s.name, s)
    return out


def dsc_signals() -> dict[str, Signal]:
    """The signals of the batched DSC laws (the fleet path records them in C or numpy)."""
    return {s.name: s for s in DSC_SIGNALS}


def law_failure(follower: str, what: str, exc: BaseException) -> str:
    """The message of an exception raised by a law: one header line, then the law's own traceback."""
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return f"the law of {follower} raised {type(exc).__name__} while {what}: {exc}\n{tb.rstrip()}"
