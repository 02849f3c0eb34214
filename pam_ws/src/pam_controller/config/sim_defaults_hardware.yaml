# Defaults of scripts/simulate without --ideal: the default hardware models (EPV lag 40 ms, LVDT and
# pressure-sensor noise, velocity estimated from the sampled position). The shipped 125 Hz tuning:
# docs/TUNING_125HZ.md, reproduced by scripts/tune_125hz.py. Loader: pam_controller/sim/defaults.py
# (schema_version 1; unknown keys are refused). SI units throughout.
schema_version: 1
description: "125 Hz defaults for the hardware models (docs/TUNING_125HZ.md)."

simulation:
  plant_rate_hz: 1000.0   # plant RK4 rate [Hz]; the controller rate must divide it
  mass_kg: 1.0            # moving mass M [kg] of plant and controller model (section 6.1)
  plant_substeps: 1       # RK4 substeps per plant step [-]
  # Added by the graph/delay work (sim/closed_loop.py, module docstring), not by the tuning: what
  # the node graph (scripts/run.sh) has, so that scripts/simulate predicts it.
  command_delay_s: 0.004  # controller tick -> valve [s]: measurement -> command 1.1 ms (bag mean of
                          # ControllerState stamp - measurement_stamp) + command DDS hop 0.45 ms +
                          # EPV node's 250 Hz hold 2 ms + 0.5 ms (the simulator's plant sees each
                          # step's end pressure, the graph's plant the hold's start)
  disturbance_delay_ticks: 1  # smcbndo uses the previous sample's d_hat (94 % of the commands in a
                              # 20 s bag; observer_node runs in parallel with smc_node)

nominal_model:            # the controllers' model (pam_controller.nominal.NominalModel)
  k_model: paper          # paper | continuous: K break at 248.3 kPa, or where the K lines cross
  tie_rule: measured      # measured | lower: K branch when both/neither candidate fits

velocity_estimator:
  bandwidth_hz: null      # raw backward difference (lag dt/2 = 4 ms): the 10 Hz tracker's 28 ms
                          # lag leaves no stable design with the EPV in the loop (TUNING_125HZ.md)

observer:                 # eq. 30 (smcbndo)
  c1_n_per_m: 1.0         # c1 [N/m]; cancels out of d_hat (shifts z only)
  c2_ns_per_m: 200.0      # c2 [N s/m]; bandwidth c2/M = 200 rad/s (a dt = 1.6, exact discretisation)

# SmcParams per scenario (one set for all scenarios). boundary_layer_mps is Gamma in m/s.
# F* = max(0.1 |f_hat|, 150 m/s^2), B* = 0.1: k/Gamma nearly constant over the stroke.
# pressure_loop_gain: the inner pressure loop c = P + L (P - P_meas) around the EPV
# (pam_controller.pressure_loop; deadbeat would be 4.52 at 8 ms / 40 ms, 7.5 leaves less delay and
# is stable below 10); reference_lead_s: the reference advanced to offset the remaining delay.
smc:
  # Retuned by the lead for the graph's measured delay (simulation.command_delay_s): the earlier
  # set (lambda 80, Gamma 4, F* 0.1, B* 0.1, L 7.5, lead 8 ms) diverged on C1, C2 and C3 once the
  # ~4 ms delay is modelled. This set is the smallest change found in a short sweep that keeps all
  # four plants bounded (sine RMS: nominal 0.8, C1 30, C2 13, C3 1.4 mm): SMC without the observer
  # needs a wide layer and large F*, B* to ride over C1's model error (the paper's Fig. 11 story).
  # A proper discrete-time retune with the delay is open work (TUNING_125HZ.md predates it).
  step: &smc_hw
    lambda_per_s: 35.0       # lambda [1/s]
    boundary_layer_mps: 20.0 # Gamma [m/s]
    eta_mps2: 0.2            # eta [m/s^2]
    f_star_fraction: 0.5     # F*/|f_hat| [-]
    f_star_floor_mps2: 150.0 # F* >= 150 m/s^2
    b_star: 0.5              # B* [-]
    max_pressure_pa: 450000.0
    pressure_loop_gain: 3.0  # L [-] (as smcbndo: stable with the delay)
    reference_lead_s: 0.018  # T [s] (as smcbndo: covers the ~4 ms delay)
    break_aware: true
  sine: *smc_hw
  exercise: *smc_hw

smcbndo:
  step: &smcbndo_hw
    lambda_per_s: 35.0       # lambda [1/s]
    boundary_layer_mps: 7.0  # Gamma [m/s]. Delay work: was 9.0; 7 with L = 3 keeps C3 <= 0.5 mm
    eta_mps2: 0.2            # eta [m/s^2]
    f_star_fraction: 0.1     # F*/|f_hat| [-]
    f_star_floor_mps2: 150.0 # F* >= 150 m/s^2
    b_star: 0.1              # B* [-]
    d_max_fraction: 0.1      # Dmax/|d_hat| [-]
    max_pressure_pa: 450000.0
    pressure_loop_gain: 3.0  # L [-]. Delay work: was 7.5, which chatters 0 <-> 450 kPa once the
                             # graph's ~4 ms command delay is in the loop (sim: C3 16 mm at 7 ms;
                             # graph 7-12 mm); 3.0 stays stable to >= 5.5 ms
    reference_lead_s: 0.018  # T [s]. Delay work: was 0.008; + the ~4 ms command delay (and more
                             # lead for the lower L)
    break_aware: true
  sine: *smcbndo_hw
  exercise: *smcbndo_hw

# PidParams per scenario (dt_s comes from --rate): the step set without feed-forward (no overshoot
# on the ideal step), the tracking set with it.
pid:
  step:
    kp_pa_per_m: 2.0e+6
    ki_pa_per_m_s: 2.0e+7
    kd_pa_s_per_m: 4.0e+4
    feedforward: false
    max_pressure_pa: 450000.0
    pressure_loop_gain: 7.5
  # A delay-aware sweep (2026-12-14, TUNING_125HZ.md status note) found kp 5e5, kd 2e4 (same ki, L):
  # sine RMS nominal/C1/C2/C3 0.19/0.41/1.36/0.19 mm in scripts/simulate against this set's
  # 0.84/1.89/2.18/1.60 mm, and spectral radius 0.97 (1.04 with the loop gain x 1.3). It is not
  # shipped: in the two-chain graph (more delay) it chattered 0 <-> 450 kPa and diverged once, and
  # this set has passed every graph test.
  sine: &pid_hw_track
    kp_pa_per_m: 1.0e+6
    ki_pa_per_m_s: 4.0e+7
    kd_pa_s_per_m: 3.0e+4
    max_pressure_pa: 450000.0
    pressure_loop_gain: 7.5
  exercise: *pid_hw_track

# Hardware models (pam_model.hardware.HardwareConfig sections valve, lvdt, pressure_sensor);
# empty = their documented defaults (40 ms EPV lag, 10 um LVDT noise, 500 Pa sensor noise, ...).
hardware: {}
