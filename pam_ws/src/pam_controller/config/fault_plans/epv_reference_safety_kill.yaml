# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md): killing the nodes of two chains, one
# kill after the other, in a run with two actuators (each entry names its chain):
#   thumb:   the EPV (the simulated plant holds its last pressure), then the reference node
#            (nothing to track: 0 Pa);
#   fingers: the safety supervisor (its heartbeat stops: controller and EPV vent after their
#            safety_timeout_s, 3.5 s).
# The first kill comes 1.5 s after the first action: the plan runner (a Python process) may start
# a second or more late on a loaded machine, and the nodes stall up to ~0.3 s while it joins the
# graph (seen: a controller without commands for 334 ms); a kill in that stall measures the stall.
# No re-arm in fingers once its supervisor is dead (the arm service is gone: refused plan action).
#   scripts/run.sh --actuators thumb,fingers --duration 9 \
#     --faults pam_ws/src/pam_controller/config/fault_plans/epv_reference_safety_kill.yaml
# t_s: scenario time [s] (0 = the scenario starts). tests/test_fault_injection.py runs this plan.
actions:
  - {t_s: 3.0, rearm: true}
  - {t_s: 4.5, kill: safety, actuators: [fingers]}
  - {t_s: 6.3, rearm: true, actuators: [thumb]}
  - {t_s: 6.5, kill: epv, actuators: [thumb]}
  - {t_s: 7.8, rearm: true, actuators: [thumb]}
  - {t_s: 8.0, kill: reference, actuators: [thumb]}
