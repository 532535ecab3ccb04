"""Distributed containment control laws (pure numpy; never imports mujoco).

Public entry points: :class:`PNDSC` (eqs. 58-65), :class:`NDSC` (baseline), the parameter objects
:class:`Gains` / :class:`NeuralConfig`, and :class:`Messages`. Laws are found by name in
:mod:`controllers.registry`.
"""

from __future__ import annotations

from controllers.dsc import NeuralDSC, coordinate_error, virtual_control, wrap_angle
from controllers.gains import GainError, Gains, InitialState, NeuralConfig
from controllers.messages import MessageError, Messages
from controllers.ndsc import NDSC
from controllers.neural import FeatureMap, build_xi
from controllers.pndsc import PNDSC

__all__ = [
    "FeatureMap",
    "GainError",
    "Gains",
    "InitialState",
    "MessageError",
    "Messages",
    "NDSC",
    "NeuralConfig",
    "NeuralDSC",
    "PNDSC",
    "build_xi",
    "coordinate_error",
    "virtual_control",
    "wrap_angle",
]
