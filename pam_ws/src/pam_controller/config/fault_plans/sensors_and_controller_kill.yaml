# Fault plan (pam_controller/fault_plan.py; docs/SAFETY.md): the LVDT and pressure-sensor faults
# one after the other, each switched off again, then the controller crashes. Each fault is preceded
# by a re-arm (safety/arm; idempotent when armed): a scheduling stall of more than 3 periods on a
# loaded machine latches the chain like a lost sensor would, and must not spoil the next fault.
#   scripts/run.sh --duration 14 --faults pam_ws/src/pam_controller/config/fault_plans/sensors_and_controller_kill.yaml
# t_s: scenario time [s] (0 = the scenario starts). tests/test_fault_injection.py runs this plan.
actions:
  - {t_s: 0.5, rearm: true}
  # LVDT spikes: 20 % of the samples off by +-5 mm (a loose connector), for 2 s.
  - {t_s: 1.0, node: lvdt, set: {fault_spike_probability: 0.2, fault_spike_magnitude_m: 0.005}}
  - {t_s: 3.0, node: lvdt, set: {fault_spike_probability: 0.0}}
  - {t_s: 3.3, rearm: true}
  # Noise burst: 50x the 10 um noise (0.5 mm std), for 2 s.
  - {t_s: 3.5, node: lvdt, set: {fault_noise_multiplier: 50.0}}
  - {t_s: 5.5, node: lvdt, set: {fault_noise_multiplier: 1.0}}
  - {t_s: 5.8, rearm: true}
  # Stuck LVDT: the reading freezes for 1 s.
  - {t_s: 6.0, node: lvdt, set: {fault_stuck: true}}
  - {t_s: 7.0, node: lvdt, set: {fault_stuck: false}}
  - {t_s: 7.3, rearm: true}
  # Pressure sensor reads 20 kPa high for 2 s.
  - {t_s: 7.5, node: pressure_sensor, set: {fault_bias_pa: 20000.0}}
  - {t_s: 9.5, node: pressure_sensor, set: {fault_bias_pa: 0.0}}
  - {t_s: 9.8, rearm: true}
  # Drift at +10 kPa/s for 2 s; the 20 kPa offset reached stays (a drifted sensor).
  - {t_s: 10.0, node: pressure_sensor, set: {fault_drift_pa_per_s: 10000.0}}
  - {t_s: 12.0, node: pressure_sensor, set: {fault_drift_pa_per_s: 0.0}}
  - {t_s: 12.2, rearm: true}
  # The controller crashes: the EPV vents once its command timeout (0.1 s) runs out.
  - {t_s: 12.5, kill: controller}
