# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md), an example of re-arming: the position
# signal is lost for 1 s, then the chain is armed again (std_srvs/Trigger on safety/arm of the
# safety supervisor; the plan is refused in a graph without one).
#   scripts/run.sh --duration 6 --faults pam_ws/src/pam_controller/config/fault_plans/dropout_and_rearm.yaml
actions:
  - {t_s: 2.0, node: lvdt, set: {fault_dropout_probability: 1.0}}
  - {t_s: 3.0, node: lvdt, set: {fault_dropout_probability: 0.0}}
  - {t_s: 3.5, rearm: true}
