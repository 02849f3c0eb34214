# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md), a small example: the emergency stop,
# engaged at the top of the eq. 45 sine (highest pressure), released 1 s later; releasing does
# not arm the chain, the rearm action (safety/arm) does.
#   scripts/run.sh --duration 5 --faults pam_ws/src/pam_controller/config/fault_plans/estop.yaml
actions:
  - {t_s: 2.0, estop: true, reason: "fault plan: e-stop test"}
  - {t_s: 3.0, estop: false, reason: "fault plan: e-stop test over"}
  - {t_s: 3.3, rearm: true}
