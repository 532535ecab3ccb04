"""Vehicle parameters of eq. (3) with Table 1 of Peng et al. 2015, as frozen, validated dataclasses."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.plant.thrusters import ThrusterParams, check_thrusters


def _check_finite(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"{name}: must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{name}: must be > 0, got {value!r}")
    if nonnegative and value < 0:
        raise ConfigError(f"{name}: must be >= 0, got {value!r}")


@dataclass(frozen=True)
class VehicleParams:
    """True plant parameters of one follower (Table 1; SI units).

    M = diag(m11, m22, m33); C(nu) nu = [-m22 v r, m11 u r, (m22 - m11) u v];
    D(nu) = diag(d_lin + d_quad * |nu|), i.e. d11 = 70 + 100|u|, d22 = 100 + 200|v|, d33 = 50 + 100|r|.

    The rigid/added split of M (used only when an ocean current acts, through the relative velocity) is not in
    the paper (reconstructed): rigid mass 180 kg and rigid yaw inertia 60 kg m^2 by default, so the added
    masses are (20, 70, 20). It must satisfy 0 < rigid <= the matching diagonal of M.
    """

    m11_kg: float = field(
        default=200.0, metadata={"doc": "Surge mass m11 of M = diag(m11, m22, m33).", "unit": "kg"}
    )
    m22_kg: float = field(default=250.0, metadata={"doc": "Sway mass m22.", "unit": "kg"})
    m33_kgm2: float = field(default=80.0, metadata={"doc": "Yaw inertia m33.", "unit": "kg m^2"})
    d_lin: tuple[float, float, float] = field(
        default=(70.0, 100.0, 50.0),
        metadata={
            "doc": "Linear damping [surge, sway, yaw], >= 0; D(nu) = diag(d_lin + d_quad |nu|).",
            "unit": "N s/m, N s/m, N m s/rad",
        },
    )
    d_quad: tuple[float, float, float] = field(
        default=(100.0, 200.0, 100.0),
        metadata={
            "doc": "Quadratic damping [surge, sway, yaw], >= 0.",
            "unit": "N s^2/m^2, N s^2/m^2, N m s^2/rad^2",
        },
    )
    rigid_mass_kg: float = field(
        default=180.0,
        metadata={
            "doc": "Rigid-body mass (the rest of m11, m22 is added mass; matters only with a current), <= "
            "m11_kg and m22_kg.",
            "unit": "kg",
        },
    )
    rigid_inertia_kgm2: float = field(
        default=60.0, metadata={"doc": "Rigid-body yaw inertia, <= m33_kgm2.", "unit": "kg m^2"}
    )
    hull_length_m: float | None = field(
        default=None,
        metadata={
            "doc": "Length of the hull (its planar outline is an ellipse of this length and `hull_beam_m`, "
            "centred on the centre of mass; docs/bodies.md); absent: the model's (`models/auv`: 2 m). Used by the "
            "clearance, the safety filter's bounding disc (radius: half the length) and, with `physics.contacts`, "
            "the contact geom.",
            "unit": "m",
        },
    )
    hull_beam_m: float | None = field(
        default=None,
        metadata={"doc": "Width (beam) of the hull; absent: the model's (`models/auv`: 0.5 m).",
                  "unit": "m"},
    )
    thrusters: tuple[ThrusterParams, ...] = field(
        default=(),
        metadata={
            "doc": "The vehicle's thrusters, one `[[vehicle.thrusters]]` table each (keys below; a follower's "
            "`vehicle = { thrusters = [...] }` replaces the whole list); absent or empty: the ideal actuator "
            "(the law's command is applied as it is). They must be able to produce every body-frame force "
            "direction.",
        },
    )

    def __post_init__(self) -> None:
        for name in ("m11_kg", "m22_kg", "m33_kgm2", "rigid_mass_kg", "rigid_inertia_kgm2"):
            _check_finite(name, getattr(self, name), positive=True)
        for name in ("d_lin", "d_quad"):
            value = getattr(self, name)
            if not isinstance(value, (tuple, list)) or len(value) != DOF:
                raise ConfigError(f"{name}: must be {DOF} numbers [surge, sway, yaw], got {value!r}")
            for axis, v in zip("uvr", value, strict=True):
                _check_finite(f"{name}[{axis}]", v, nonnegative=True)
            object.__setattr__(self, name, tuple(float(v) for v in value))
        if self.rigid_mass_kg > min(self.m11_kg, self.m22_kg):
            raise ConfigError(
                f"rigid_mass_kg: must be <= m11_kg and m22_kg (added mass >= 0), got {self.rigid_mass_kg}"
            )
        for name in ("hull_length_m", "hull_beam_m"):
            if getattr(self, name) is not None:
                _check_finite(name, getattr(self, name), positive=True)
                object.__setattr__(self, name, float(getattr(self, name)))
        if not isinstance(self.thrusters, (tuple, list)) or not all(
            isinstance(t, ThrusterParams) for t in self.thrusters
        ):
            raise ConfigError(f"thrusters: must be a sequence of ThrusterParams, got {self.thrusters!r}")
        object.__setattr__(self, "thrusters", tuple(self.thrusters))
        check_thrusters(self.thrusters)
        if self.rigid_inertia_kgm2 > self.m33_kgm2:
            raise ConfigError(
                f"rigid_inertia_kgm2: must be <= m33_kgm2 (added inertia >= 0), got {self.rigid_inertia_kgm2}"
            )

    @property
    def mass_diag(self) -> np.ndarray:
        """diag(M) = [m11, m22, m33] (3,)."""
        return np.array([self.m11_kg, self.m22_kg, self.m33_kgm2])

    @property
    def rigid_diag(self) -> np.ndarray:
        """diag(M_RB) = [m, m, Iz] (3,)."""
        return np.array([self.rigid_mass_kg, self.rigid_mass_kg, self.rigid_inertia_kgm2])


@dataclass(frozen=True)
class FleetParams:
    """Per-vehicle parameters stacked for vectorised maths (M vehicles, arrays of shape (M, 3))."""

    mass: np.ndarray
    rigid: np.ndarray
    d_lin: np.ndarray
    d_quad: np.ndarray
    added: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "added", self.mass - self.rigid)

    @classmethod
    def stack(cls, params: Sequence[VehicleParams]) -> FleetParams:
        return cls(
            mass=np.array([p.mass_diag for p in params], dtype=float).reshape(-1, DOF),
            rigid=np.array([p.rigid_diag for p in params], dtype=float).reshape(-1, DOF),
            d_lin=np.array([p.d_lin for p in params], dtype=float).reshape(-1, DOF),
            d_quad=np.array([p.d_quad for p in params], dtype=float).reshape(-1, DOF),
        )
