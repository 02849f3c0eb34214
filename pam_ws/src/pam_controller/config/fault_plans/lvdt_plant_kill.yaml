# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md): the sensor side killed, in a run with
# two actuators: the LVDT node of thumb (no Position: the controller's watchdog vents), the plant
# of fingers (both sensors sample sim/plant_state, so both stop: the controller vents).
#   scripts/run.sh --actuators thumb,fingers --duration 6 \
#     --faults pam_ws/src/pam_controller/config/fault_plans/lvdt_plant_kill.yaml
# The kills come 2 s after the first action: the plan runner may start late, and the nodes stall
# up to ~0.3 s while it joins the graph (epv_reference_safety_kill.yaml).
# t_s: scenario time [s] (0 = the scenario starts). tests/test_fault_injection.py runs this plan.
actions:
  - {t_s: 3.0, rearm: true}
  - {t_s: 5.0, kill: lvdt, actuators: [thumb]}
  - {t_s: 5.0, kill: plant, actuators: [fingers]}
