"""Each controller node starts from its config YAML, documents every parameter there, and refuses a
bad parameter with a ConfigError that names the field."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import rclpy
import yaml
from pam_graph.node_main import EXIT_CONFIG, run_node
from pam_graph.params import ConfigError
from rclpy.parameter import Parameter

from pam_controller.observer_node import ObserverNode
from pam_controller.pid import PidParams
from pam_controller.recorder_node import RecorderNode
from pam_controller.reference_node import ReferenceNode
from pam_controller.safety_node import SafetyNode
from pam_controller.smc import SmcParams
from pam_controller.smc_node import CONTROLLERS, NODE_MANAGED_FIELDS, SmcNode

CONFIG = Path(__file__).resolve().parents[1] / "config"
NODES = {"observer": ObserverNode, "smc": SmcNode, "reference": ReferenceNode,
         "recorder": RecorderNode, "safety": SafetyNode}


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def yaml_params(name: str) -> dict:
    data = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())
    assert list(data) == ["/**"], f"{name}.yaml: expected the '/**: ros__parameters:' layout"
    return _flat(data["/**"]["ros__parameters"])


def node_params(node) -> dict:
    names = node.list_parameters([], 0).names
    builtin = {"use_sim_time", "start_type_description_service"}  # every rclpy node has these
    return {n: node.get_parameter(n).value for n in names if n not in builtin}


def make(name: str, context, tmp_path: Path, *, params_file: bool = True, overrides=()):
    kwargs = {"context": context, "parameter_overrides": list(overrides)}
    if params_file:
        kwargs["cli_args"] = ["--ros-args", "--params-file", str(CONFIG / f"{name}.yaml")]
    if name == "recorder":  # never leave bags in the working directory
        kwargs["parameter_overrides"].append(Parameter("output_dir", value=str(tmp_path)))
    node = NODES[name](**kwargs)
    return node


def dispose(node) -> None:
    close = getattr(node, "close", None)
    if close:
        close()
    node.destroy_node()


@pytest.mark.parametrize("name", list(NODES))
def test_node_starts_from_its_yaml_which_lists_every_parameter(name, context, tmp_path):
    node = make(name, context, tmp_path)
    try:
        declared = node_params(node)
    finally:
        dispose(node)
    in_yaml = yaml_params(name)
    assert set(in_yaml) == set(declared), f"{name}.yaml vs declared parameters"
    if name == "recorder":
        in_yaml["output_dir"] = str(tmp_path)
    for key, value in in_yaml.items():
        assert declared[key] == value, f"{name}.yaml: {key}"


@pytest.mark.parametrize("name", list(NODES))
def test_yaml_values_are_the_code_defaults(name, context, tmp_path):
    node = make(name, context, tmp_path, params_file=False)
    try:
        defaults = node_params(node)
    finally:
        dispose(node)
    in_yaml = yaml_params(name)
    if name == "recorder":
        defaults["output_dir"] = in_yaml["output_dir"]
    for key, value in in_yaml.items():
        want = pytest.approx(value, rel=1e-12) if isinstance(value, float) else value
        assert defaults[key] == want, f"{name}: {key}"


@pytest.mark.parametrize("name, param, value, match", [
    ("observer", "period_s", -0.008, "period_s"),
    ("observer", "observer.c2_ns_per_m", 1.0e5, "observer"),  # c2/M above the Nyquist limit
    ("observer", "observer.method", "rk4", "observer.method"),
    ("observer", "model.F1", 0.0, "model.F1"),
    ("observer", "velocity.bandwidth_hz", 100.0, "velocity.bandwidth_hz"),
    ("smc", "smc.b_star", 1.5, "smc.b_star"),
    ("smc", "max_pressure_pa", float("nan"), "max_pressure_pa"),
    ("smc", "pid.anti_windup", "clamp", "pid.anti_windup"),
    ("smc", "stale_periods", 0, "stale_periods"),
    ("smc", "model.mass_kg", "heavy", "model.mass_kg"),
    ("smc", "soft_limit.position_m", 0.09, "soft_limit.position_m"),  # no pressure holds it
    ("safety", "heartbeat_period_s", 0.0, "heartbeat_period_s"),
    ("reference", "scenario", "zigzag", "scenario"),
    ("reference", "amplitude_m", 0.2, "amplitude_m"),
    ("recorder", "storage", "zip", "storage"),
    ("recorder", "topics", ["all", "/x"], "topics"),
    ("recorder", "flush_period_s", 0.0, "flush_period_s"),
])
def test_bad_parameter_raises_config_error_naming_it(name, param, value, match, context, tmp_path):
    with pytest.raises(ConfigError, match=match.replace(".", r"\.")):
        make(name, context, tmp_path, overrides=[Parameter(param, value=value)])


def test_unknown_controller_lists_the_valid_ones(context, tmp_path):
    with pytest.raises(ConfigError) as err:
        make("smc", context, tmp_path, overrides=[Parameter("controller", value="lqr")])
    message = str(err.value)
    assert "'controller'" in message and "'lqr'" in message
    assert f"valid: {', '.join(CONTROLLERS)}" in message
    assert CONTROLLERS == ("smc", "smcbndo", "pid")


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_controller_constructs(controller, context, tmp_path):
    node = make("smc", context, tmp_path,
                overrides=[Parameter("controller", value=controller)])
    try:
        assert node.controller.name == controller
        assert node.use_observer == (controller == "smcbndo")
    finally:
        dispose(node)


def test_every_controller_design_field_is_a_parameter(context, tmp_path):
    node = make("smc", context, tmp_path)
    try:
        names = set(node_params(node))
    finally:
        dispose(node)
    for prefix, cls in (("smc", SmcParams), ("pid", PidParams)):
        for field in dataclasses.fields(cls):
            if field.name not in NODE_MANAGED_FIELDS:
                assert f"{prefix}.{field.name}" in names, f"{cls.__name__}.{field.name}"


def test_config_error_exits_with_code_2(tmp_path):
    def bad():
        return ReferenceNode(parameter_overrides=[Parameter("scenario", value="zigzag")])

    assert run_node(bad, args=[]) == EXIT_CONFIG
