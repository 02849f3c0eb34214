# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md): the EPV's faults, the loss of the
# position signal, the emergency stop, each followed by re-arming (safety/arm of the safety
# supervisor), then the pressure sensor crashes. Each fault is preceded by a re-arm (idempotent when
# armed): a scheduling stall of more than 3 periods on a loaded machine latches the chain like a
# lost sensor would, and must not spoil the next fault.
#   scripts/run.sh --duration 11 --faults pam_ws/src/pam_controller/config/fault_plans/valve_dropout_estop_sensor_kill.yaml
# t_s: scenario time [s] (0 = the scenario starts). tests/test_fault_injection.py runs this plan.
actions:
  - {t_s: 0.5, rearm: true}
  # Slow valve: 5x the 40 ms time constant, for 2 s.
  - {t_s: 1.0, node: epv, set: {fault_slow_factor: 5.0}}
  - {t_s: 3.0, node: epv, set: {fault_slow_factor: 1.0}}
  - {t_s: 3.3, rearm: true}
  # Stuck valve: the muscle pressure freezes, whatever the command, for 1 s.
  - {t_s: 3.5, node: epv, set: {fault_stuck: true}}
  - {t_s: 4.5, node: epv, set: {fault_stuck: false}}
  - {t_s: 5.2, rearm: true}
  # The position signal is lost for 0.5 s: the controller's watchdog vents and latches.
  - {t_s: 5.5, node: lvdt, set: {fault_dropout_probability: 1.0}}
  - {t_s: 6.0, node: lvdt, set: {fault_dropout_probability: 0.0}}
  - {t_s: 6.3, rearm: true}
  - {t_s: 7.2, rearm: true}
  # Emergency stop for 1 s, released, armed again.
  - {t_s: 7.5, estop: true, reason: "fault plan: e-stop test"}
  - {t_s: 8.5, estop: false, reason: "fault plan: e-stop test over"}
  - {t_s: 8.8, rearm: true}
  - {t_s: 9.7, rearm: true}
  # The pressure sensor crashes: the controller's pressure watchdog vents.
  - {t_s: 10.0, kill: pressure_sensor}
