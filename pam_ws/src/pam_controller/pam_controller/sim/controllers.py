"""What the simulator needs to build a controller: a :class:`ControllerSpec` and :func:`build`.

The simulator uses the same classes as the ROS nodes (``SlidingModeController``, ``PidController``,
``NonlinearDisturbanceObserver``, ``VelocityEstimator``); this module only assembles them for a
batch of N plants at a given controller sample time.
"""

from __future__ import annotations

import dataclasses

from pam_controller.interfaces import Controller
from pam_controller.nominal import NominalModel
from pam_controller.observer import DEFAULT_C1_N_PER_M, NonlinearDisturbanceObserver
from pam_controller.pid import PidController, PidParams
from pam_controller.smc import SlidingModeController, SmcParams
from pam_controller.velocity import DEFAULT_BANDWIDTH_HZ

#: Controller names accepted by :class:`ControllerSpec` (and ``scripts/simulate --controller``).
CONTROLLERS = ("smc", "smcbndo", "pid")


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A controller of the simulator, by value.

    kind: ``"smc"``, ``"smcbndo"`` (SMC + observer, eq. 31) or ``"pid"``.
    smc: SMC / SMCBNDO design parameters (ignored for pid).
    pid: PID gains (ignored for smc/smcbndo); its ``dt_s`` is replaced by the controller period.
    observer_c1_n_per_m: c1 [N/m] of eq. 30 (smcbndo only).
    observer_c2_ns_per_m: c2 [N s/m] of eq. 30 (smcbndo only); None: the observer's default
        bandwidth (``pam_controller.observer.DEFAULT_BANDWIDTH_RAD_S``) times M.
    velocity_bandwidth_hz: bandwidth of the velocity estimator in hardware mode [Hz]; None: the raw
        backward difference. Ideal mode uses the true velocity.
    nominal: the controllers' model of the plant (default: eqs. 8-11 nominal, M = 1 kg).
    """

    kind: str = "smcbndo"
    smc: SmcParams = dataclasses.field(default_factory=SmcParams)
    pid: PidParams = dataclasses.field(default_factory=PidParams)
    observer_c1_n_per_m: float = DEFAULT_C1_N_PER_M
    observer_c2_ns_per_m: float | None = None
    velocity_bandwidth_hz: float | None = DEFAULT_BANDWIDTH_HZ
    nominal: NominalModel = dataclasses.field(default_factory=NominalModel)

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLERS:
            raise ValueError(f"controller: unknown {self.kind!r}; valid: {', '.join(CONTROLLERS)}")

    @property
    def uses_observer(self) -> bool:
        """True for smcbndo."""
        return self.kind == "smcbndo"

    def parameters(self) -> dict[str, object]:
        """The parameters that matter for ``kind``, as a JSON-ready dict (SI, field names)."""
        if self.kind == "pid":
            return dict(dataclasses.asdict(self.pid))
        out: dict[str, object] = dict(dataclasses.asdict(self.smc))
        if not self.uses_observer:
            out.pop("d_max_fraction")
            out.pop("d_max_floor_n")
        else:
            out["observer_c1_n_per_m"] = self.observer_c1_n_per_m
            out["observer_c2_ns_per_m"] = self.observer_c2_ns_per_m
        return out


def build(
    spec: ControllerSpec, n: int, dt_s: float, *, observer_pressure_held: bool = False
) -> tuple[Controller, NonlinearDisturbanceObserver | None]:
    """(controller, observer or None) for N plants at the controller period ``dt_s`` [s].

    ``observer_pressure_held``: the observer's pressure input is the pressure held over the previous
    sample (True for the valve-less ideal simulation, see ``observer.py``).
    """
    if spec.kind == "pid":
        return PidController(spec.pid.replace(dt_s=dt_s), spec.nominal, n), None
    controller = SlidingModeController(spec.smc.replace(dt_s=dt_s), spec.nominal, n,
                                       use_observer=spec.uses_observer)
    if not spec.uses_observer:
        return controller, None
    observer = NonlinearDisturbanceObserver(
        spec.observer_c1_n_per_m,
        spec.observer_c2_ns_per_m,
        dt_s,
        spec.nominal,
        n=n,
        pressure_held=observer_pressure_held,
    )
    return controller, observer
