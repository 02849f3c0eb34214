"""Parameter groups shared by the controller nodes (observer_node, smc_node): the nominal model, the
velocity estimator, the input limits, and a string-array helper that pam_graph.params lacks.

Layer 2 helper: declares parameters on a node through :mod:`pam_graph.params` (unit, range,
ConfigError naming the field) and builds the layer-1 objects from them. A library ValueError (a
combination the library refuses) becomes a ConfigError naming the parameter group.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeVar

from pam_graph.params import ConfigError, declare_bool, declare_choice, declare_float, declare_int
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node

from pam_controller.nominal import K_MODELS, TIE_RULES, NominalModel
from pam_controller.position_gate import (
    DEFAULT_MAX_ACCELERATION_MPS2,
    DEFAULT_MAX_CONSECUTIVE,
    DEFAULT_NOISE_STD_M,
    PositionGate,
)
from pam_controller.velocity import DEFAULT_BANDWIDTH_HZ, VelocityEstimator
from pam_model.coefficients import FIELDS, NOMINAL, CoefficientError, PlantCoefficients

T = TypeVar("T")

#: Generous ranges of the model coefficients per unit, only to refuse typos (1e9 instead of 1e-9):
#: the library validates the physics (F1 > 0, p_break in (0, 1e6) Pa).
_COEFF_RANGES = {
    "N": (-1.0e4, 1.0e4), "N/Pa": (1.0e-9, 1.0), "N/m": (-1.0e6, 1.0e6),
    "N/(m*Pa)": (-1.0e3, 1.0e3), "N*s/m": (-1.0e5, 1.0e5), "N*s/(m*Pa)": (-1.0e2, 1.0e2),
    "Pa": (1.0, 1.0e6),
}


def library(node: Node, group: str, build: Callable[[], T]) -> T:
    """``build()``, with a library ValueError turned into a ConfigError naming the group."""
    try:
        return build()
    except (ValueError, CoefficientError) as exc:
        raise ConfigError(f"parameters '{group}.*' of node '{node.get_name()}': {exc}") from None


def declare_period(node: Node, default_s: float = 0.008) -> float:
    """``period_s``: the Position sample period the node runs at [s] (125 Hz: 0.008 s)."""
    return declare_float(node, "period_s", default_s, "s",
                         "sample period of the Position stream; dt of velocity and observer",
                         1.0e-4, 1.0)


def declare_nominal(node: Node) -> NominalModel:
    """``model.*``: the controller's model of the plant (eqs. 8-14) and the mass it assumes."""
    values = {}
    for name, (unit, what) in FIELDS.items():
        low, high = _COEFF_RANGES[unit]
        values[name] = declare_float(node, f"model.{name}", getattr(NOMINAL, name), unit,
                                     f"nominal model: {what}", low, high)
    mass = declare_float(node, "model.mass_kg", 1.0, "kg", "moving mass M the model assumes",
                         1.0e-3, 100.0)
    k_model = declare_choice(node, "model.k_model", "paper", K_MODELS,
                             "K(P) break: the paper's p_break, or where the K lines cross")
    tie_rule = declare_choice(node, "model.tie_rule", "measured", TIE_RULES,
                              "K branch when both or neither candidate pressures are consistent")
    return library(node, "model", lambda: NominalModel(PlantCoefficients(**values), mass_kg=mass,
                                                       k_model=k_model, tie_rule=tie_rule))


def declare_velocity(node: Node, period_s: float) -> VelocityEstimator:
    """``velocity.bandwidth_hz``: the alpha-beta tracker's bandwidth (0: raw difference)."""
    nyquist = 0.5 / period_s
    bw = declare_float(node, "velocity.bandwidth_hz", DEFAULT_BANDWIDTH_HZ, "Hz",
                       "velocity estimator bandwidth, below the Nyquist frequency; "
                       "0 = raw backward difference", 0.0, 0.999 * nyquist)
    return library(node, "velocity",
                   lambda: VelocityEstimator(period_s, 1, None if bw == 0.0 else bw))


def declare_position_gate(node: Node, period_s: float) -> PositionGate:
    """``position_gate.*``: the plausibility gate on Position samples (position_gate.py)."""
    enabled = declare_bool(node, "position_gate.enabled", True,
                           "refuse implausible Position samples (LVDT spikes)")
    accel = declare_float(node, "position_gate.max_acceleration_mps2",
                          DEFAULT_MAX_ACCELERATION_MPS2, "m/s^2",
                          "plausible acceleration a_max; bound = a_max period^2 + 6 sqrt(6) "
                          "noise_std_m", 1.0, 1.0e4)
    noise = declare_float(node, "position_gate.noise_std_m", DEFAULT_NOISE_STD_M, "m",
                          "LVDT noise std the bound allows for", 0.0, 1.0e-3)
    runs = declare_int(node, "position_gate.max_consecutive", DEFAULT_MAX_CONSECUTIVE, "samples",
                       "refusals in a row after which the next implausible sample restarts the "
                       "velocity tracker at it (v = 0)", 0, 1000)
    return library(node, "position_gate", lambda: PositionGate(
        period_s, accel if enabled else math.inf, noise, runs))


def declare_input_limits(node: Node) -> tuple[float, float, float]:
    """``input.*``: bounds beyond which a received value is refused as bad input.

    Returns (max_abs_position_m [m], min_pressure_pa [Pa], max_pressure_pa [Pa]).
    """
    pos = declare_float(node, "input.max_abs_position_m", 0.1, "m",
                        "|x| and |xd| above this are refused (the muscle strokes 0.05 m)",
                        1.0e-3, 10.0)
    p_min = declare_float(node, "input.min_pressure_pa", -20.0e3, "Pa",
                          "measured gauge pressures below this are refused (sensor noise reads "
                          "slightly negative at ambient)", -101.325e3, 0.0)
    p_max = declare_float(node, "input.max_pressure_pa", 1.0e6, "Pa",
                          "measured gauge pressures above this are refused", 1.0e3, 1.0e7)
    return pos, p_min, p_max


def declare_string_array(node: Node, name: str, default: Sequence[str], description: str,
                         read_only: bool = True) -> list[str]:
    """A string-array parameter (pam_graph.params has no helper for one); ConfigError if bad."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     type=ParameterType.PARAMETER_STRING_ARRAY)
    try:
        value = node.declare_parameter(name, list(default), descriptor).value
    except (InvalidParameterTypeException, InvalidParameterValueException,
            ParameterException) as exc:
        raise ConfigError(f"parameter '{name}' of node '{node.get_name()}': {exc}") from None
    if value is None or isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"parameter '{name}' of node '{node.get_name()}': expected a list of "
                          f"strings, got {value!r}")
    return list(value)


__all__ = ["declare_input_limits", "declare_nominal", "declare_period",
           "declare_string_array", "declare_velocity", "library"]
