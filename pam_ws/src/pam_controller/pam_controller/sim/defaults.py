"""Controller defaults of the simulator CLI, from ``pam_controller/config/sim_defaults_*.yaml``.

Two files: ``sim_defaults_ideal.yaml`` (``--ideal``: the paper's section 6.1 values, "paper mode"
with ``--rate 1000``) and ``sim_defaults_hardware.yaml`` (hardware models: the shipped 125 Hz
defaults, written by the tuning work). Schema (``schema_version: 1``; every key is checked, unknown
keys are refused naming the file and the key)::

    schema_version: 1
    description: free text
    simulation: {plant_rate_hz, mass_kg, plant_substeps,
                 command_delay_s, disturbance_delay_ticks}   # the last two optional
    nominal_model: {k_model, tie_rule}            # pam_controller.nominal.NominalModel
    velocity_estimator: {bandwidth_hz}             # hardware mode; null = raw difference
    observer: {c1_n_per_m, c2_ns_per_m}            # eq. 30; c2 null = the observer's default
    smc: {step: {...}, sine: {...}, exercise: {...}}       # SmcParams fields
    smcbndo: {step: {...}, sine: {...}, exercise: {...}}   # SmcParams fields
    pid: {step: {...}, sine: {...}, exercise: {...}}       # PidParams fields (dt_s from --rate)
    hardware: {valve: {...}, lvdt: {...}, pressure_sensor: {...}}   # optional, HardwareConfig
    rates:                                         # optional: defaults per controller rate
      125.0: {observer: {...}, smcbndo: {...}, ...}  # any of the sections above but rates

``simulation.command_delay_s`` [s] (optional, default 0): the transport/compute delay from a
controller tick to the valve (``closed_loop.simulate(command_delay_s=...)``), applied in hardware
mode only (``--ideal`` has none); ``simulation.disturbance_delay_ticks`` (optional, default 0): the
age in controller ticks of the d_hat SMCBNDO uses (``closed_loop.simulate``), hardware mode only.

Within a scenario's section missing fields keep the dataclass defaults (``SmcParams()`` is the
paper's step set, ``PidParams()`` the PID's own defaults). ``rates`` maps a controller rate [Hz]
to sections that *replace* the file's own ones at that rate (each validated as at the top level):
:meth:`SimDefaults.at_rate` returns the defaults that apply at a rate, the file's top level where
the rate has no entry. The ideal file keeps the paper's values at its top level (paper mode,
1 kHz) and the 125 Hz tuning of docs/TUNING_125HZ.md under ``rates: {125.0: ...}``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from pam_controller.nominal import NominalModel
from pam_controller.pid import PidParams
from pam_controller.sim.controllers import CONTROLLERS, ControllerSpec
from pam_controller.sim.scenarios import SCENARIOS
from pam_controller.smc import SmcParams
from pam_model.hardware import HardwareConfig, HardwareParamError


def _config_dir() -> Path:
    """``pam_controller/config`` of the source tree (also what a ``--symlink-install`` build
    imports), else the installed ``share/pam_controller/config``."""
    source = Path(__file__).resolve().parents[2] / "config"
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return source
    return Path(get_package_share_directory("pam_controller")) / "config"


CONFIG_DIR = _config_dir()
IDEAL_DEFAULTS = CONFIG_DIR / "sim_defaults_ideal.yaml"
HARDWARE_DEFAULTS = CONFIG_DIR / "sim_defaults_hardware.yaml"

SCHEMA_VERSION = 1
_TOP = (
    "schema_version",
    "description",
    "simulation",
    "nominal_model",
    "velocity_estimator",
    "observer",
    *CONTROLLERS,
    "hardware",
    "rates",
)
_REQUIRED = ("schema_version", "simulation", "observer", *CONTROLLERS)
_SIMULATION = {"plant_rate_hz": float, "mass_kg": float, "plant_substeps": int}
_SIMULATION_OPTIONAL = {"command_delay_s": float, "disturbance_delay_ticks": int}
_NOMINAL = ("k_model", "tie_rule")


class DefaultsError(ValueError):
    """A defaults file is invalid; the message names the file and the key."""


@dataclasses.dataclass(frozen=True)
class SimDefaults:
    """The content of one defaults file."""

    source: str
    plant_rate_hz: float
    mass_kg: float
    plant_substeps: int
    nominal: dict[str, str]
    velocity_bandwidth_hz: float | None
    observer_c1_n_per_m: float
    observer_c2_ns_per_m: float | None
    smc: dict[str, dict[str, SmcParams]]  # controller -> scenario -> params (smc, smcbndo)
    pid: dict[str, PidParams]  # scenario -> params
    hardware: HardwareConfig
    rates: dict[float, SimDefaults] = dataclasses.field(default_factory=dict)  # rate [Hz] -> ...
    command_delay_s: float = 0.0  # controller tick -> valve, hardware mode only [s]
    disturbance_delay_ticks: int = 0  # age of the d_hat SMCBNDO uses, hardware mode only [ticks]

    def at_rate(self, rate_hz: float) -> SimDefaults:
        """The defaults that apply at controller rate ``rate_hz`` [Hz]: the ``rates`` entry of that
        rate (relative tolerance 1e-9), else these."""
        for rate, entry in self.rates.items():
            if abs(rate - float(rate_hz)) <= 1e-9 * rate:
                return entry
        return self

    def controller_spec(self, kind: str, scenario: str) -> ControllerSpec:
        """The :class:`ControllerSpec` of ``kind`` for ``scenario`` with these defaults."""
        nominal = NominalModel(mass_kg=self.mass_kg, **self.nominal)
        smc = self.smc["smcbndo" if kind == "smcbndo" else "smc"][scenario]
        return ControllerSpec(
            kind=kind,
            smc=smc,
            pid=self.pid[scenario],
            observer_c1_n_per_m=self.observer_c1_n_per_m,
            observer_c2_ns_per_m=self.observer_c2_ns_per_m,
            velocity_bandwidth_hz=self.velocity_bandwidth_hz,
            nominal=nominal,
        )


def _mapping(
    data: Any, where: str, allowed: tuple[str, ...] | None = None, required: tuple[str, ...] = ()
) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise DefaultsError(f"{where}: expected a mapping, got {type(data).__name__}")
    if allowed is not None:
        unknown = [str(k) for k in data if k not in allowed]
        if unknown:
            raise DefaultsError(f"{where}: unknown key(s) {unknown}; valid: {', '.join(allowed)}")
    missing = [k for k in required if k not in data]
    if missing:
        raise DefaultsError(f"{where}: missing key(s) {missing}")
    return data


def _number(value: Any, where: str, kind: type = float, none_ok: bool = False) -> Any:
    if value is None and none_ok:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DefaultsError(f"{where}: expected a number, got {value!r}")
    if kind is int and int(value) != value:
        raise DefaultsError(f"{where}: expected a whole number, got {value!r}")
    return kind(value)


def _params(cls: type, data: Any, where: str) -> Any:
    fields = tuple(f.name for f in dataclasses.fields(cls))
    data = _mapping(data, where, fields)
    if "dt_s" in data:
        raise DefaultsError(f"{where}: dt_s is set from the controller rate, remove it")
    try:
        return cls(**dict(data))
    except (TypeError, ValueError) as exc:
        raise DefaultsError(f"{where}: {exc}") from None


def _per_scenario(cls: type, data: Any, where: str) -> dict[str, Any]:
    data = _mapping(data, where, SCENARIOS, SCENARIOS)
    return {name: _params(cls, data[name] or {}, f"{where}.{name}") for name in SCENARIOS}


def _rates(top: Mapping[str, Any], source: str) -> dict[float, SimDefaults]:
    """The ``rates`` entries: each merged over the top level (sections replaced whole)."""
    data = _mapping(top.get("rates") or {}, f"{source}: rates")
    out: dict[float, SimDefaults] = {}
    for key, entry in data.items():
        where = f"{source}: rates.{key}"
        rate = _number(key, where)
        if not rate > 0.0:
            raise DefaultsError(f"{where}: the rate must be > 0 Hz")
        sections = _mapping(entry or {}, where, tuple(k for k in _TOP if k not in (
            "schema_version", "rates")))
        merged = {k: v for k, v in top.items() if k != "rates"}
        merged.update(sections)
        out[float(rate)] = defaults_from_mapping(merged, where)
    return out


def defaults_from_mapping(data: Any, source: str) -> SimDefaults:
    """Validate a parsed defaults file (schema in the module docstring)."""
    top = _mapping(data, source, _TOP, _REQUIRED)
    if top["schema_version"] != SCHEMA_VERSION:
        raise DefaultsError(
            f"{source}: schema_version: expected {SCHEMA_VERSION}, got {top['schema_version']!r}"
        )
    sim = _mapping(
        top["simulation"],
        f"{source}: simulation",
        (*_SIMULATION, *_SIMULATION_OPTIONAL),
        tuple(_SIMULATION),
    )
    values = {
        k: _number(sim[k], f"{source}: simulation.{k}", kind) for k, kind in _SIMULATION.items()
    }
    delay = _number(sim.get("command_delay_s", 0.0), f"{source}: simulation.command_delay_s")
    if not (math.isfinite(delay) and delay >= 0.0):
        raise DefaultsError(f"{source}: simulation.command_delay_s: must be >= 0 s, got {delay}")
    d_ticks = _number(
        sim.get("disturbance_delay_ticks", 0), f"{source}: simulation.disturbance_delay_ticks", int
    )
    if d_ticks < 0:
        raise DefaultsError(
            f"{source}: simulation.disturbance_delay_ticks: must be >= 0, got {d_ticks}"
        )
    if values["plant_rate_hz"] <= 0 or values["mass_kg"] <= 0 or values["plant_substeps"] < 1:
        raise DefaultsError(
            f"{source}: simulation: need plant_rate_hz > 0 Hz, mass_kg > 0 kg and "
            f"plant_substeps >= 1, got {dict(sim)}"
        )
    nominal = dict(_mapping(top.get("nominal_model") or {}, f"{source}: nominal_model", _NOMINAL))
    try:
        NominalModel(**nominal)
    except (TypeError, ValueError) as exc:
        raise DefaultsError(f"{source}: nominal_model: {exc}") from None
    vel = _mapping(
        top.get("velocity_estimator") or {}, f"{source}: velocity_estimator", ("bandwidth_hz",)
    )
    obs = _mapping(
        top["observer"],
        f"{source}: observer",
        ("c1_n_per_m", "c2_ns_per_m"),
        ("c1_n_per_m", "c2_ns_per_m"),
    )
    try:
        hardware = HardwareConfig.from_mapping(top.get("hardware") or {}, f"{source}: hardware")
    except HardwareParamError as exc:
        raise DefaultsError(str(exc)) from None
    return SimDefaults(
        source=source,
        plant_rate_hz=values["plant_rate_hz"],
        mass_kg=values["mass_kg"],
        plant_substeps=values["plant_substeps"],
        nominal=nominal,
        velocity_bandwidth_hz=_number(
            vel.get("bandwidth_hz", 10.0),
            f"{source}: velocity_estimator.bandwidth_hz",
            none_ok=True,
        ),
        observer_c1_n_per_m=_number(obs["c1_n_per_m"], f"{source}: observer.c1_n_per_m"),
        observer_c2_ns_per_m=_number(
            obs["c2_ns_per_m"], f"{source}: observer.c2_ns_per_m", none_ok=True
        ),
        smc={k: _per_scenario(SmcParams, top[k], f"{source}: {k}") for k in ("smc", "smcbndo")},
        pid=_per_scenario(PidParams, top["pid"], f"{source}: pid"),
        hardware=hardware,
        rates=_rates(top, source),
        command_delay_s=delay,
        disturbance_delay_ticks=d_ticks,
    )


def load_defaults(path: str | Path) -> SimDefaults:
    """Load and validate a defaults file; errors name the file and the key."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DefaultsError(f"{path}: cannot read defaults file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise DefaultsError(f"{path}: not valid YAML ({exc})") from None
    return defaults_from_mapping(data, str(path))


def default_file(ideal: bool) -> Path:
    """The defaults file for ideal (paper) mode or hardware mode."""
    return IDEAL_DEFAULTS if ideal else HARDWARE_DEFAULTS
