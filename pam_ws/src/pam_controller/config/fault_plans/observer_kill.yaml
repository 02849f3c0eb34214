# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md): kill SMCBNDO's disturbance observer.
# smc_node (on_stale_estimate: vent) commands 0 Pa once no d_hat is fresher than 3 periods, with
# FAULT_NOT_ARMED, latched to the end (a re-arm would be needed, and the observer is gone).
#   scripts/run.sh --duration 6 \
#     --faults pam_ws/src/pam_controller/config/fault_plans/observer_kill.yaml
# t_s: scenario time [s] (0 = the scenario starts). tests/test_fault_injection.py runs this plan.
actions:
  - {t_s: 3.0, rearm: true}
  - {t_s: 4.5, kill: observer}
