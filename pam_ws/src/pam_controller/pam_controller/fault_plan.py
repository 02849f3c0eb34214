"""Fault plans: timed actions on a running graph, parsed and validated (pure: yaml, no rclpy).

A fault plan is a YAML file (examples in ``config/fault_plans/``)::

    # t_s: scenario time [s] of the action: 0 when the scenario starts (the reference leaves 0 m),
    # the time axis of scripts/run.sh's "scenario time" and of the report.
    actions:
      - {t_s: 2.0, node: lvdt, set: {fault_dropout_probability: 1.0}}  # a runtime fault switch
      - {t_s: 3.0, node: lvdt, set: {fault_dropout_probability: 0.0}}
      - {t_s: 4.0, estop: true, reason: "plan: e-stop test"}            # engage the e-stop
      - {t_s: 5.0, estop: false}                                        # release it
      - {t_s: 6.0, kill: controller}                                    # SIGKILL that node
      - {t_s: 7.0, rearm: true, actuators: [thumb]}                     # only in /thumb

Each entry has ``t_s`` (a number >= 0, s) and exactly one action:

* ``set`` with ``node``: parameters of that node set while it runs (rcl_interfaces/SetParameters).
  Only the runtime fault switches ``fault_*`` of the node's params file qualify (the other
  parameters are read at start-up and fixed: ``scripts/run.sh --param`` sets those); the value must
  have the type of the file's default (a number for a float, true/false for a bool). Ranges are the
  node's (``ros2 param describe``): it refuses an out-of-range value, and the run then fails.
* ``estop``: true engages, false releases the e-stop (pam_msgs/SetEStop on ``safety/set_estop``);
  optional ``reason`` (text).
* ``rearm: true``: arms the chain again after a latched vent (std_srvs/Trigger on
  ``pam_graph.topics.ARM_SERVICE``, the safety supervisor's) - only in a graph that has one (the
  plan is refused otherwise); ``success = false`` (e.g. inputs still stale) fails the run.
* ``kill``: a node of the chain (``KILLABLE``), killed with SIGKILL, a crash; ``recorder`` (one for
  all chains) too. After ``kill: safety`` (the supervisor) a chain has no e-stop or arm service:
  a later ``estop`` or ``rearm`` in it is refused.

Optional ``actuators`` (a list of names, default: every actuator of the run) restricts an entry to
those chains. Entries run in time order (equal times in file order). Every applied action is marked
in the bag of each chain it acts on: a pam_msgs/ExperimentMarker on ``experiment/marker``
(``KIND_OTHER``, ``EVENT_START`` stamped the instant the action is applied) whose ``segment_id``
says what happened (:meth:`Action.segment_id`, e.g. ``fault:lvdt:fault_dropout_probability=1.0``).

:func:`parse_plan` refuses a bad plan with a :class:`PlanError` naming the file and the entry.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

#: Prefix of the runtime fault switches of pam_hw_sim's nodes (pam_hw_sim/faults.py).
FAULT_PREFIX = "fault_"
#: Chain nodes a plan may kill (run_graph.CHAIN_NODES), and the one recorder of the run.
KILLABLE = ("plant", "epv", "lvdt", "pressure_sensor", "observer", "safety", "controller",
            "reference", "recorder")
#: The node serving the estop and rearm actions: none of those in a chain after it is killed.
SUPERVISOR = "safety"
#: Node that is one for the whole run, not one per chain.
GLOBAL_NODES = ("recorder",)
KINDS = ("set", "estop", "rearm", "kill")
_ENTRY_KEYS = {"t_s", "node", "reason", "actuators", *KINDS}


class PlanError(ValueError):
    """A bad fault plan; the message names the file and the entry."""


@dataclass(frozen=True)
class Action:
    """One timed action of a plan.

    ``t_s`` [s] scenario time; ``kind`` one of :data:`KINDS`; ``node`` the target node (set, kill);
    ``values`` the parameters to set ``{name: value}`` (set) or ``{"engage": bool}`` (estop);
    ``actuators`` the chains it applies to (empty: all); ``index`` its place in the file (0-based).
    """

    t_s: float
    kind: str
    node: str = ""
    values: Mapping[str, bool | float | int | str] = field(default_factory=dict)
    reason: str = ""
    actuators: tuple[str, ...] = ()
    index: int = 0

    def segment_id(self) -> str:
        """The marker's segment_id, e.g. ``fault:lvdt:fault_stuck=true``, ``fault:kill:epv``."""
        if self.kind == "set":
            return f"fault:{self.node}:" + ",".join(f"{k}={format_value(v)}"
                                                   for k, v in self.values.items())
        if self.kind == "estop":
            return f"fault:estop:engage={format_value(self.values['engage'])}"
        if self.kind == "kill":
            return f"fault:kill:{self.node}"
        return "fault:rearm"

    def applies_to(self, actuator: str) -> bool:
        return not self.actuators or actuator in self.actuators


def format_value(value: object) -> str:
    """A parameter value as in a segment_id: true/false, floats with a '.' (``1.0``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _entry_error(source: str, index: int, entry: object, message: str) -> PlanError:
    t = entry.get("t_s") if isinstance(entry, Mapping) else None
    where = f"actions[{index}]" + (f" (t_s {t})" if t is not None else "")
    return PlanError(f"fault plan {source}: {where}: {message}")


def _check_value(name: str, value: object, default: object) -> bool | float | int | str:
    """``value`` for a parameter whose params-file default is ``default``; ValueError if its type
    differs (a ROS double parameter refuses a bool, a bool refuses a number)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{name}: expected true or false (the default is "
                             f"{format_value(default)}), got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name}: expected a number, got {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ValueError(f"{name}: {value!r} is not a finite number")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name}: expected a whole number, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ValueError(f"{name}: expected a string, got {value!r}")
    return value


def parse_entry(entry: object, index: int, source: str,
                settable: Mapping[str, Mapping[str, object]], actuators: Sequence[str],
                rearm_available: bool) -> Action:
    """One entry of ``actions`` as an :class:`Action` (module docstring); PlanError if bad."""
    def error(message: str) -> PlanError:
        return _entry_error(source, index, entry, message)

    if not isinstance(entry, Mapping):
        raise error("expected a mapping like {t_s: 2.0, node: lvdt, set: {...}}, got "
                    f"{entry!r}")
    unknown = sorted(set(entry) - _ENTRY_KEYS)
    if unknown:
        raise error(f"unknown key(s) {', '.join(map(str, unknown))}; valid: "
                    f"{', '.join(sorted(_ENTRY_KEYS))}")
    t = entry.get("t_s")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 <= t < float("inf"):
        raise error(f"t_s: expected a number of seconds >= 0 (scenario time), got {t!r}")
    kinds = [k for k in KINDS if k in entry]
    if len(kinds) != 1:
        raise error(f"expected exactly one action of {', '.join(KINDS)}, got "
                    f"{', '.join(kinds) or 'none'}")
    kind = kinds[0]
    reason = entry.get("reason", "")
    if not isinstance(reason, str):
        raise error(f"reason: expected a text, got {reason!r}")
    chains = entry.get("actuators", [])
    if not isinstance(chains, list) or not all(isinstance(a, str) for a in chains):
        raise error(f"actuators: expected a list of names, got {chains!r}")
    bad_chains = [a for a in chains if a not in actuators]
    if bad_chains:
        raise error(f"actuators: {', '.join(bad_chains)} not in this run; valid: "
                    f"{', '.join(actuators)}")
    if "node" in entry and kind != "set":
        raise error("node: only with set (kill names its node itself: kill: NODE)")
    common = {"t_s": float(t), "reason": reason, "actuators": tuple(chains), "index": index}
    if kind == "set":
        node = entry.get("node")
        if node not in settable:
            raise error(f"node: {node!r} has no runtime fault switches; valid: "
                        f"{', '.join(sorted(settable))}")
        values = entry["set"]
        if not isinstance(values, Mapping) or not values:
            raise error(f"set: expected a mapping {{fault_...: value}}, got {values!r}")
        checked: dict[str, bool | float | int | str] = {}
        for name, value in values.items():
            if name not in settable[node]:
                raise error(f"set: {node} has no runtime parameter {name!r}; valid: "
                            f"{', '.join(sorted(settable[node]))}")
            try:
                checked[name] = _check_value(name, value, settable[node][name])
            except ValueError as exc:
                raise error(f"set: {exc}") from None
        return Action(kind=kind, node=node, values=checked, **common)
    if kind == "estop":
        if not isinstance(entry["estop"], bool):
            raise error(f"estop: expected true (engage) or false (release), got {entry['estop']!r}")
        return Action(kind=kind, values={"engage": entry["estop"]}, **common)
    if kind == "rearm":
        if entry["rearm"] is not True:
            raise error(f"rearm: expected true, got {entry['rearm']!r}")
        if not rearm_available:
            raise error("rearm: this graph has no arm service (pam_graph.topics has no "
                        "ARM_SERVICE)")
        return Action(kind=kind, **common)
    node = entry["kill"]
    if node not in KILLABLE:
        raise error(f"kill: unknown node {node!r}; valid: {', '.join(KILLABLE)}")
    if node in GLOBAL_NODES and chains:
        raise error(f"kill: {node} is one for the whole run; it takes no actuators")
    return Action(kind=kind, node=node, **common)


def parse_plan(data: object, source: str, settable: Mapping[str, Mapping[str, object]],
               actuators: Sequence[str], duration_s: float | None = None,
               rearm_available: bool = False) -> list[Action]:
    """The actions of a loaded plan ``data``, in execution order (time, then file order).

    ``settable``: per node, its runtime parameters and their params-file defaults (the types);
    ``actuators``: the chains of the run; ``duration_s``: the run's scenario length [s] (an action
    at or after it would never run: refused). Raises :class:`PlanError` naming ``source``.
    """
    if not isinstance(data, Mapping) or set(data) != {"actions"}:
        raise PlanError(f"fault plan {source}: expected one key 'actions' holding a list of "
                        f"entries, got {data!r:.200}")
    entries = data["actions"]
    if not isinstance(entries, list) or not entries:
        raise PlanError(f"fault plan {source}: actions: expected a non-empty list of entries")
    actions = [parse_entry(e, i, source, settable, actuators, rearm_available)
               for i, e in enumerate(entries)]
    if duration_s is not None:
        for a, e in zip(actions, entries, strict=True):
            if a.t_s >= duration_s:
                raise _entry_error(source, a.index, e, f"t_s: {a.t_s:g} s is not before the end "
                                   f"of the run (--duration {duration_s:g} s): it would never run")
    killed: dict[tuple[str, str], int] = {}
    for a, e in zip(actions, entries, strict=True):
        if a.kind != "kill":
            continue
        for chain in ([""] if a.node in GLOBAL_NODES else (a.actuators or actuators)):
            if (chain, a.node) in killed:
                raise _entry_error(source, a.index, e, f"kill: {a.node} is killed already by "
                                   f"actions[{killed[(chain, a.node)]}]")
            killed[(chain, a.node)] = a.index
    for a, e in zip(actions, entries, strict=True):  # the supervisor's services die with it
        for chain in (a.actuators or actuators) if a.kind in ("estop", "rearm") else ():
            k = killed.get((chain, SUPERVISOR))
            if k is not None and (actions[k].t_s, k) < (a.t_s, a.index):
                raise _entry_error(source, a.index, e, f"{a.kind}: the supervisor of {chain} is "
                                   f"killed by actions[{k}] before: no service to call "
                                   "(restrict the entry with actuators)")
    return sorted(actions, key=lambda a: (a.t_s, a.index))


def load_plan(path: Path | str, settable: Mapping[str, Mapping[str, object]],
              actuators: Sequence[str], duration_s: float | None = None,
              rearm_available: bool = False) -> list[Action]:
    """:func:`parse_plan` of the YAML file ``path``; PlanError for a missing or unreadable file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PlanError(f"fault plan {path}: cannot read it: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise PlanError(f"fault plan {path}: not valid YAML: {exc}") from None
    return parse_plan(data, str(path), settable, actuators, duration_s, rearm_available)


def settable_parameters(params_files: Mapping[str, Path]) -> dict[str, dict[str, object]]:
    """``{node: {fault_param: default}}`` from each node's ROS params file (``/**:`` /
    ``ros__parameters``); nodes without ``fault_*`` parameters are left out."""
    out: dict[str, dict[str, object]] = {}
    for node, path in params_files.items():
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
        params = data.get("/**", {}).get("ros__parameters", {})
        faults = {k: v for k, v in params.items() if k.startswith(FAULT_PREFIX)}
        if faults:
            out[node] = faults
    return out
