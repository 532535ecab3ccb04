"""A small heterogeneous scenario (as a plain TOML-like dict) shared by the equation, fleet and key tests.

Every per-axis quantity has three distinct values and every follower its own masses, damping and disturbance,
so that a swapped axis, a swapped vehicle or a dropped term cannot cancel out. The edges carry weights != 1 and
one follower hears two leaders.
"""

from __future__ import annotations

import copy
from typing import Any

from auv_mujoco.scenario.load import parse_scenario

BASE: dict[str, Any] = {
    "name": "hetero",
    "simulation": {"duration_s": 0.12, "timestep_s": 0.0005, "control_period_s": 0.001, "seed": 11},
    "vehicle": {"m11_kg": 200.0, "m22_kg": 250.0, "m33_kgm2": 80.0, "d_lin": [70.0, 100.0, 50.0],
                "d_quad": [100.0, 200.0, 100.0], "rigid_mass_kg": 180.0, "rigid_inertia_kgm2": 60.0},
    "disturbance": {"mean": [20.0, -12.0, 5.0], "sigma": [25.0, 15.0, 6.0], "gamma_w": [0.5, 2.0, 0.2]},
    "paths": {"base": {"kind": "sine", "start": [0.0, 0.0], "velocity": [0.7, 0.1], "amplitude_m": 4.0,
                       "period_s": 30.0}},
    "leaders": [
        {"name": "L1", "path": "base", "offset": [3.0, 0.5]},
        {"name": "L2", "path": "base", "offset": [-2.0, 2.5]},
        {"name": "L3", "path": "base", "offset": [-2.5, -2.0]},
    ],
    "followers": [
        {"name": "F1", "eta0": [-2.0, -0.6, 0.45], "nu0": [0.4, -0.1, 0.05],
         "vehicle": {"m11_kg": 230.0, "m22_kg": 310.0, "m33_kgm2": 95.0, "d_lin": [60.0, 130.0, 45.0],
                     "d_quad": [90.0, 240.0, 70.0], "rigid_mass_kg": 190.0, "rigid_inertia_kgm2": 55.0},
         "disturbance": {"mean": [15.0, -8.0, 3.0]}},
        {"name": "F2", "eta0": [-4.0, 1.4, -0.3], "nu0": [0.2, 0.15, -0.08],
         "vehicle": {"m11_kg": 170.0, "m22_kg": 205.0, "m33_kgm2": 62.0, "d_lin": [85.0, 95.0, 58.0],
                     "d_quad": [120.0, 170.0, 115.0], "rigid_mass_kg": 150.0, "rigid_inertia_kgm2": 40.0},
         "disturbance": {"sigma": [10.0, 30.0, 2.0], "gamma_w": [1.0, 0.3, 3.0]}},
        {"name": "F3", "eta0": [-3.3, -2.7, 2.9], "nu0": [-0.3, 0.2, 0.12]},
        {"name": "F4", "eta0": [-1.5, 2.2, -2.8], "nu0": [0.1, -0.25, -0.1],
         "vehicle": {"m11_kg": 260.0, "m22_kg": 280.0, "m33_kgm2": 110.0, "d_lin": [75.0, 105.0, 40.0],
                     "d_quad": [80.0, 210.0, 95.0]}},
    ],
    "network": {"edges": ["F1 <- L1", ["F1", "F4", 0.7], ["F2", "L2", 1.5], "F2 <- F1", ["F3", "L3", 0.8],
                          ["F3", "L1", 0.4], "F3 <- F2", ["F4", "F3", 1.3], "F4 <- L2"]},
    "controller": {
        "kind": "pndsc",
        "nominal_mass_scale": [0.9, 1.15, 0.8],
        "gains": {"k1": [4.0, 6.0, 3.0], "k2": [900.0, 1300.0, 170.0], "kappa": [1800.0, 2700.0, 750.0],
                  "Gamma": 8000.0, "k_W": 0.02, "gamma_s": 0.03},
        "neural": {"n_hidden": 7, "activation": "sigmoid", "sigmoid_a": 1.7, "bias": 0.8, "t_d_s": 0.004,
                   "nu_scale": [0.8, 0.6, 0.4], "tau_scale": [900.0, 700.0, 150.0], "weight_scale": 1.2,
                   "seed": 4},
    },
}
"""The heterogeneous base scenario: 4 followers with their own Table-1-like parameters, 3 leaders."""

CURRENT = {"speed_mps": 0.35, "direction_rad": 2.2, "speed_sigma_mps": 0.04, "direction_sigma_rad": 0.15,
           "gamma_speed": 0.3, "gamma_direction": 0.6}


def data(**changes: Any) -> dict[str, Any]:
    """A deep copy of BASE with dotted-path changes, e.g. data(**{"controller.gains.k1": [1, 2, 3]}).

    A path through a list uses the index: "followers.1.vehicle.m11_kg". None deletes the key."""
    d = copy.deepcopy(BASE)
    for path, value in changes.items():
        parts = path.split(".")
        node: Any = d
        for p in parts[:-1]:
            node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = copy.deepcopy(value)
        elif value is None:
            node.pop(last, None)
        else:
            node[last] = copy.deepcopy(value)
    return d


def scenario(**changes: Any):
    return parse_scenario(data(**changes), source="hetero")
