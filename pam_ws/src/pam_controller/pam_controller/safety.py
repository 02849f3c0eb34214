"""Safety logic of one actuator chain, free of ROS: position soft limit, re-arm latch, supervisor.

Three small pieces, each used by one node (layer 2) and unit-tested on its own
(``test/test_safety.py``). Fault bits are the values of ``SafetyState`` / ``ControllerState``
``FAULT_*`` (repeated here so that this module needs no message package).

* :class:`SoftLimit` (smc_node): the reference is held at or below ``soft_limit_m``, and above
  it the pressure command is capped at the nominal static pressure that holds the limit.
* :class:`RearmLatch` (smc_node): measurement data missing while the law was running for longer
  than a grace time (from the sample stamps) latches the controller at 0 Pa until an explicit
  re-arm, however soon the data then comes back.
* :class:`Supervisor` (safety_node): the e-stop and the arming state of the chain, what
  ``safety/state`` says, and whether an arm request is granted.
* :class:`SupervisorWatch` (smc_node): the loss of the supervisor, i.e. of its ``safety/state``
  heartbeat, which vents and latches the controller (nobody could e-stop it any more).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: FAULT_* bits of SafetyState / ControllerState (dimensionless).
FAULT_POSITION_STALE = 1
FAULT_PRESSURE_STALE = 2
FAULT_ESTOP = 4
FAULT_BAD_INPUT = 8
FAULT_SOFT_LIMIT = 16
FAULT_SATURATED = 32
FAULT_NOT_ARMED = 64
#: Faults of lost or old measurements: the ones that latch a running controller.
STALE_FAULTS = FAULT_POSITION_STALE | FAULT_PRESSURE_STALE
#: Faults with which the controller commands 0 Pa instead of its law.
VENT_FAULTS = FAULT_ESTOP | FAULT_NOT_ARMED | STALE_FAULTS

_FAULT_NAMES = {FAULT_POSITION_STALE: "position stale", FAULT_PRESSURE_STALE: "pressure stale",
                FAULT_ESTOP: "e-stop", FAULT_BAD_INPUT: "bad input",
                FAULT_SOFT_LIMIT: "soft limit", FAULT_SATURATED: "saturated",
                FAULT_NOT_ARMED: "not armed"}


def fault_names(flags: int) -> str:
    """``flags`` as words, e.g. ``"position stale, not armed"`` (``"none"`` for 0)."""
    names = [name for bit, name in _FAULT_NAMES.items() if flags & bit]
    return ", ".join(names) or "none"


# --- soft limit (controller) --------------------------------------------------------------------

@dataclass(frozen=True)
class SoftLimit:
    """Position soft limit of the controller: the reference held below it, the command capped above.

    soft_limit_m: the soft limit [m] of contraction (default of the nodes: 45 mm, 90 % of the
        25 % maximum contraction of the 0.2 m muscle).
    hold_pressure_pa: the static pressure [Pa] that holds the moving mass at ``soft_limit_m`` in
        the controller's nominal model (eq. 5 inverted, ``pam_model.model.equilibrium_pressure``).

    Two rules, both a comparison or two per control step:

    * :meth:`limits_reference`: a reference above the limit is replaced by the limit at rest
      (xd = soft limit, xd' = xd'' = 0), so the law itself steers the muscle to the limit and no
      further, with its own damping;
    * :meth:`apply`: while the *measured* position lies above the limit (an overshoot, a
      disturbance, a law gone wrong) the command is capped at the holding pressure: any more would
      push the muscle further up. Both set FAULT_SOFT_LIMIT.

    Why not a cap that ramps down with the position (tried first: from the holding pressure at
    45 mm to 0 Pa at 50 mm, 48 kPa/mm): it is a position feedback loop through the plant's static
    map, which near 45 mm is very flat on plant C1 (206 kPa hold 30 mm, 211 kPa 45 mm: ~3 mm/kPa),
    so its loop gain is ~150 and, with the valve's 40 ms lag, it oscillated: a 49 mm step on C1
    swung between -52 and +55 mm in the node graph (RMS error 51 mm; 0.5 mm without it). The
    constant cap is no feedback on position, and the clamped reference keeps the law's own loop.
    """

    soft_limit_m: float
    hold_pressure_pa: float

    def __post_init__(self) -> None:
        for name in ("soft_limit_m", "hold_pressure_pa"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}: must be finite, got {getattr(self, name)!r}")
        if not self.hold_pressure_pa > 0.0:
            raise ValueError(f"hold_pressure_pa: {self.hold_pressure_pa!r} Pa must be above 0")

    def limits_reference(self, reference_m: float) -> bool:
        """True if the reference ``reference_m`` [m] lies above the limit (replace it by the limit
        at rest)."""
        return reference_m > self.soft_limit_m

    def apply(self, pressure_pa: float, position_m: float) -> tuple[float, int]:
        """``(command [Pa], FAULT_SOFT_LIMIT or 0)``: ``pressure_pa`` capped at the holding
        pressure while ``position_m`` [m] lies above the soft limit; never raised."""
        if position_m <= self.soft_limit_m:
            return pressure_pa, 0
        return min(pressure_pa, self.hold_pressure_pa), FAULT_SOFT_LIMIT


# --- re-arm latch (controller) -------------------------------------------------------------------

class RearmLatch:
    """The controller's latch: after stale inputs while running, 0 Pa until re-armed.

    ``running`` becomes true when the law commanded (:meth:`law_ran`). At each control step on an
    accepted Position, :meth:`observe` gets the gap between its stamp and the previous accepted
    Position's, and the age of the latest pressure sample at that stamp. While running, a gap or an
    age beyond ``threshold_ns = max(stale_ns, latch_after_ns)`` latches, recording the fault and
    the time; one beyond ``stale_ns`` only (the controller vented for it: watchdog or stale
    pressure) is a recovery. With ``latch_after_ns = 0`` every stale vent latches.

    From the sample stamps, not the wall clock: what latches is measurement data that was really
    missing (an LVDT dropout, a dead pressure sensor, refused NaN samples), not a controller
    process that was itself late in receiving it (seen: ~170 ms without deliveries to one controller
    of a two-chain graph on 2 overloaded cores while its sensors' stamps had no gap over 40 ms).
    Such a stall still vents (the watchdog, and Positions too old by the wall clock are refused).

    Why a grace time is offered (smc_node's ``latch_after_s``; default 0 = none, as issue 6 asks;
    scripts/run.sh sets 0.5 s for the shared VM's whole-graph stalls): the vent
    starts at once in any case; the latch decides whether the law may *resume* by itself. Within
    about 2.5 valve time constants (40 ms) of venting the muscle has not yet deflated (8 % of its
    pressure left after 0.1 s), so resuming re-applies about the pressure it had, without moving the
    hand anew; after a longer outage the hand has dropped, and re-pressurising would move it again,
    so that needs the operator. It also keeps a sensor process's scheduling stall on a loaded
    machine (gaps of up to 40 ms measured) from latching a run.

    The latch clears only on a **fresh arming** seen on ``safety/state`` (:meth:`safety_state`):
    armed, e-stop released, stamped *after* the latch. safety_node stamps each state with the time
    it began (the last e-stop or arming change), not with the time it is republished, so its
    heartbeat of an arming that predates the latch cannot clear it; only an arm request after the
    latch can. A disarm or e-stop ends ``running``. With ``require_rearm = False`` nothing latches
    (the law resumes when the data is back, the pre-supervisor behaviour).
    """

    def __init__(self, require_rearm: bool = True, stale_ns: int = 0,
                 latch_after_ns: int = 0) -> None:
        if stale_ns < 0 or latch_after_ns < 0:
            raise ValueError(f"stale_ns, latch_after_ns: {stale_ns!r}, {latch_after_ns!r} ns; "
                             "must be >= 0")
        self.require_rearm = require_rearm
        self.stale_ns = int(stale_ns)
        self.threshold_ns = max(int(stale_ns), int(latch_after_ns))
        self.running = False
        #: The stale fault(s) that latched (0 = not latched), and when [ns].
        self.latched_faults = 0
        self.latched_ns: int | None = None
        self.latches = 0
        self.recoveries = 0  # stale gaps within the grace time, while running

    @property
    def latched(self) -> bool:
        return self.latched_faults != 0

    def law_ran(self) -> None:
        """The control law commanded a pressure (not latched, nothing to vent for)."""
        self.running = True

    def observe(self, position_gap_ns: int, pressure_age_ns: int, now_ns: int) -> bool:
        """A control step at ``now_ns`` [ns] on an accepted Position ``position_gap_ns`` [ns] after
        the previous one, with a pressure sample ``pressure_age_ns`` [ns] old at its stamp (0 for
        none yet); True if this latched. A few comparisons: it runs on every step."""
        if not self.running or self.latched or not self.require_rearm:
            return False
        limit = self.threshold_ns
        faults = ((FAULT_POSITION_STALE if position_gap_ns > limit else 0)
                  | (FAULT_PRESSURE_STALE if pressure_age_ns > limit else 0))
        if not faults:
            if position_gap_ns > self.stale_ns:
                self.recoveries += 1
            return False
        self.latched_faults = faults
        self.latched_ns = int(now_ns)
        self.running = False
        self.latches += 1
        return True

    def safety_state(self, estop_engaged: bool, armed: bool, stamp_ns: int) -> bool:
        """A SafetyState arrived (``stamp_ns``: when its state began); True if it cleared the
        latch (a fresh arming)."""
        if not armed or estop_engaged:
            self.running = False
            return False
        if not self.latched or self.latched_ns is None or stamp_ns <= self.latched_ns:
            return False
        self.latched_faults, self.latched_ns = 0, None
        return True

    def latch(self, faults: int, now_ns: int) -> None:
        """Latch now for ``faults`` (e.g. FAULT_NOT_ARMED: the supervisor is lost), running or
        not: cleared like any latch, by an arming stamped after ``now_ns`` [ns]. Ignored with
        ``require_rearm = False`` and when latched already (the first cause is kept)."""
        if not self.require_rearm or self.latched:
            return
        self.latched_faults = int(faults)
        self.latched_ns = int(now_ns)
        self.running = False
        self.latches += 1


# --- supervisor heartbeat (controller) ---------------------------------------------------------

class SupervisorWatch:
    """Loss of the safety supervisor, seen from the controller: no ``safety/state`` for
    ``timeout_ns`` once one has been heard.

    safety_node republishes its state every ``heartbeat_period_s`` (1 s) and at once on a change;
    if it dies, the controller would keep its last (armed) state and nobody could e-stop the chain
    any more. So once a state was heard, silence for ``timeout_ns`` (smc_node's
    ``safety_timeout_s``, 3.5 s = 3 heartbeats and a margin for a stalled supervisor) is a loss:
    the node vents and latches (:meth:`RearmLatch.latch`, FAULT_NOT_ARMED). A controller that never
    heard a supervisor (started without one, ``provide_estop_service``) is not watched.

    The node drives it from a one-shot timer reset by each SafetyState (no per-sample work):
    :meth:`heard` on each state, :meth:`check` when the timer fires.
    """

    def __init__(self, timeout_ns: int) -> None:
        if timeout_ns <= 0:
            raise ValueError(f"timeout_ns: {timeout_ns!r} ns; must be > 0")
        self.timeout_ns = int(timeout_ns)
        self.heard_ns: int | None = None  # when the latest SafetyState arrived [ns]
        self.lost = False
        self.losses = 0

    def heard(self, now_ns: int) -> bool:
        """A SafetyState arrived at ``now_ns`` [ns]; True if it ends a loss (the supervisor is
        back; the latch still needs an arming stamped after it)."""
        back = self.lost
        self.heard_ns, self.lost = int(now_ns), False
        return back

    def check(self, now_ns: int) -> bool:
        """True if the supervisor is lost at ``now_ns`` [ns] and was not before (the node then
        vents and latches once)."""
        if self.lost or self.heard_ns is None or now_ns - self.heard_ns < self.timeout_ns:
            return False
        self.lost = True
        self.losses += 1
        return True


# --- supervisor (safety_node) --------------------------------------------------------------------

@dataclass(frozen=True)
class Answer:
    """The outcome of a service request: granted or refused, and the message for the caller."""

    success: bool
    message: str


class Supervisor:
    """E-stop and arming state of one chain (safety_node's logic), and its ``safety/state``.

    * e-stop engaged: not armed either; releasing it does not arm (SetEStop.srv);
    * :meth:`arm` is refused while the e-stop is engaged, while the controller's latest state
      reports stale inputs, or when no controller state was heard for ``controller_timeout_ns``;
      arming when armed already is a re-arm (it clears a latched controller, :class:`RearmLatch`);
    * :attr:`stamp_ns`: when the present e-stop / arming state began (start, engage, release,
      arm): the ``header.stamp`` of ``safety/state``, also of its heartbeats;
    * the controller's faults (its latest ``controller_state.fault_flags``, without
      FAULT_SATURATED, which is normal operation) are part of :attr:`fault_flags`: armed with
      FAULT_NOT_ARMED means the supervisor permits but the controller is not armed (latched, or
      no reference).

    :meth:`due` tells the node to publish now: an e-stop or arming change at once, a change of the
    controller's faults alone at most every ``min_interval_ns`` (they may toggle at the control
    rate).
    """

    def __init__(self, start_armed: bool, now_ns: int, controller_timeout_ns: int,
                 min_interval_ns: int) -> None:
        self.estop_engaged = False
        self.armed = bool(start_armed)
        self.reason = ("started armed" if start_armed
                       else "started: not armed (call the arm service)")
        self.stamp_ns = int(now_ns)
        self.controller_faults = 0
        self.controller_heard_ns: int | None = None
        self.controller_timeout_ns = int(controller_timeout_ns)
        self.min_interval_ns = int(min_interval_ns)
        self._dirty = True  # publish the initial state
        self._urgent = True
        self._published_ns: int | None = None

    # --- what safety/state says ---------------------------------------------------------------

    @property
    def fault_flags(self) -> int:
        """Own faults (e-stop, not armed) | the controller's reported faults."""
        own = (FAULT_ESTOP if self.estop_engaged else 0) | (0 if self.armed else FAULT_NOT_ARMED)
        return own | self.controller_faults

    def due(self, now_ns: int) -> bool:
        """True if safety/state should be published now (a change; see the class docstring)."""
        if not self._dirty:
            return False
        return (self._urgent or self._published_ns is None
                or now_ns - self._published_ns >= self.min_interval_ns)

    def published(self, now_ns: int) -> None:
        """The node published the state at ``now_ns`` (a change or a heartbeat)."""
        self._dirty = self._urgent = False
        self._published_ns = int(now_ns)

    def _change(self, reason: str, now_ns: int) -> None:
        self.reason = reason
        # Strictly increasing: two changes within one clock tick still order after each other.
        self.stamp_ns = max(int(now_ns), self.stamp_ns + 1)
        self._dirty = self._urgent = True

    # --- requests -----------------------------------------------------------------------------

    def set_estop(self, engage: bool, reason: str, now_ns: int) -> Answer:
        """Engage (vent, disarm) or release (stays not armed) the e-stop."""
        why = f": {reason}" if reason else ""
        if engage:
            if self.estop_engaged:
                return Answer(True, "e-stop already engaged: the chain vents (0 Pa)")
            self.estop_engaged, self.armed = True, False
            self._change(f"e-stop engaged{why}", now_ns)
            return Answer(True, "e-stop engaged: the chain vents (0 Pa) until released and armed")
        if not self.estop_engaged:
            return Answer(True, "e-stop was not engaged; the chain stays "
                          + ("armed" if self.armed else "not armed"))
        self.estop_engaged = False
        self._change(f"e-stop released{why}; not armed", now_ns)
        return Answer(True, "e-stop released; the chain stays vented until armed "
                      "(arm service)")

    def arm(self, now_ns: int, reason: str = "") -> Answer:
        """Arm (or re-arm) the chain, unless something forbids it (the message says what)."""
        if self.estop_engaged:
            return Answer(False, "refused: the e-stop is engaged; release it first")
        heard = self.controller_heard_ns
        if heard is None or now_ns - heard > self.controller_timeout_ns:
            age = "never" if heard is None else f"not for {(now_ns - heard) * 1e-9:.2f} s"
            return Answer(False, f"refused: controller_state heard {age}; is the controller "
                          "running?")
        if self.controller_faults & STALE_FAULTS:
            return Answer(False, "refused: the controller reports stale inputs ("
                          f"{fault_names(self.controller_faults & STALE_FAULTS)}); "
                          "restore the measurements first")
        was_armed = self.armed
        self.armed = True
        why = f": {reason}" if reason else ""
        self._change(("re-armed" if was_armed else "armed") + why, now_ns)
        return Answer(True, "re-armed" if was_armed else "armed: the controller may command "
                      "pressure")

    # --- the controller's state ---------------------------------------------------------------

    def controller_state(self, fault_flags: int, now_ns: int) -> None:
        """A ``controller_state`` with ``fault_flags`` arrived at ``now_ns`` [ns]."""
        self.controller_heard_ns = int(now_ns)
        faults = int(fault_flags) & ~FAULT_SATURATED
        if faults != self.controller_faults:
            self.controller_faults = faults
            self._dirty = True  # not urgent: rate-limited
