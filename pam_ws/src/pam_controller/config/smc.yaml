# Parameters of smc_node (pam_controller/smc_node.py): the tracking controller. ROS 2 params-file
# format; every value states its unit. Load with
#   ros2 run pam_controller smc_node --ros-args --params-file config/smc.yaml
# smc.* and observer defaults follow config/sim_defaults_*.yaml (the paper's section 6.1 step set).
/**:
  ros__parameters:
    controller: smcbndo       # smc (eq. 20) | smcbndo (eq. 31, needs observer_node) | pid
    period_s: 0.008           # Position sample period = controller period [s] (125 Hz)
    stale_periods: 3          # position/pressure/reference older than this many periods: vent [periods]
    pressure_wait_s: 0.002    # a Position waits this long for its period's pressure sample [s]; 0 = never
    max_pressure_pa: 300000.0 # pressure command limit [Pa gauge]; commands are clamped to [0, this]
    provide_estop_service: false # serve safety/set_estop here (false: safety_node serves it)
    require_rearm: true       # data missing while running latches at 0 Pa until re-armed [-]
    latch_after_s: 0.0        # ... when missing longer than this too (sample stamps) [s]; 0 = any
                              # stale gap latches (run.sh: 0.5 s, docs/SAFETY.md)
    safety_timeout_s: 3.5     # no safety/state for this long (once one came): supervisor lost,
                              # vent and latch until armed again [s] (3 of its 1 s heartbeats + margin)
    on_stale_estimate: vent   # smcbndo without a fresh d_hat: vent (latched if running) | fallback
                              # (d_hat = 0, eq. 20) [-]
    soft_limit:               # position soft limit (smc_node.py, safety.SoftLimit)
      position_m: 0.045       # [m] (90 % of 50 mm): references held here, above it the command is
                              # capped at the nominal holding pressure of this position
    smc:                      # SMC / SMCBNDO design (eqs. 17-20, 31); Gamma read as m/s (smc.py)
      lambda_per_s: 150.0     # sliding surface slope lambda [1/s]
      boundary_layer_mps: 2.0 # boundary layer Gamma [m/s]
      eta_mps2: 0.2           # reaching margin eta [m/s^2]
      f_star_fraction: 0.3    # F* = f_star_fraction |f_hat| [-]
      f_star_floor_mps2: 0.0  # lower bound on F* [m/s^2]
      b_star: 0.3             # gain uncertainty B* [-], < 1
      d_max_fraction: 0.1     # Dmax = d_max_fraction |d_hat| [-] (smcbndo)
      d_max_floor_n: 0.0      # lower bound on Dmax [N] (smcbndo)
      direction_deadband_mps: 0.0  # |x'| at or below which inflation/deflation is held [m/s]
      pressure_loop_gain: 0.0 # inner pressure loop c = P + L (P - P_meas) around the valve [-]; 0 = off
      reference_lead_s: 0.0   # reference advanced by T: xd + T xd' + T^2/2 xd'' [s]; 0 = off
      state_prediction_s: 0.0 # measured x, x' predicted Tp ahead with the model [s]; 0 = off
      break_aware: false      # break-aware command at the K break (smc.py) [-]; false = plain law
      gap_lookahead: false    # with break_aware (smcbndo): look-ahead command in the K gap [-]
    pid:                      # PID baseline (pid.py defaults); dt = period_s, clamp = max_pressure_pa
      kp_pa_per_m: 1000000.0      # proportional gain [Pa/m]
      ki_pa_per_m_s: 5000000.0    # integral gain [Pa/(m*s)]
      kd_pa_s_per_m: 30000.0      # derivative gain, on the measured velocity [Pa*s/m]
      derivative_setpoint_weight: 0.0  # weight c of xd' in the D term [-]
      tracking_time_s: 0.05       # back-calculation time constant [s]
      pressure_loop_gain: 0.0     # inner pressure loop c = P + L (P - P_meas) [-]; 0 = off
      reference_lead_s: 0.0       # reference advanced by T: xd + T xd' + T^2/2 xd'' [s]; 0 = off
      anti_windup: conditional    # conditional | back_calculation | none
      feedforward: true           # add the static pressure that holds xd (eq. 5 inverted)
    # Nominal model of the plant (eqs. 8-14; defaults: eqs. 8-11 at full precision, NOMINAL).
    model:
      F0: -103.35633          # contractile force offset, eq. 8 [N]
      F1: 0.00071974544       # contractile force slope, eq. 8 [N/Pa]
      K01: 15010.71           # stiffness offset, branch 1 (P <= p_break), eq. 9 [N/m]
      K11: -0.0570256932      # stiffness slope, branch 1, eq. 9 [N/(m*Pa)]
      K02: -259.787           # stiffness offset, branch 2 (P > p_break), eq. 9 [N/m]
      K12: 0.008583153863     # stiffness slope, branch 2, eq. 9 [N/(m*Pa)]
      B0i: 52.08              # damping offset, inflation (x' > 0), eq. 10 [N*s/m]
      B1i: -0.0001245         # damping slope, inflation, eq. 10 [N*s/(m*Pa)]
      B0d: -3.19              # damping offset, deflation (x' < 0), eq. 11 [N*s/m]
      B1d: 0.00009022         # damping slope, deflation, eq. 11 [N*s/(m*Pa)]
      p_break: 248300.0       # K(P) branch break, eq. 9 [Pa]
      mass_kg: 1.0            # moving mass M the model assumes [kg] (section 6: 1 kg)
      k_model: paper          # paper | continuous (break where the K lines cross, ~232.8 kPa)
      tie_rule: measured      # measured | lower: K branch when both/neither candidate fits
    velocity:
      bandwidth_hz: 10.0      # alpha-beta velocity estimator [Hz], < 1/(2 period_s); 0 = raw difference
    position_gate:            # refuses implausible Position samples, LVDT spikes (position_gate.py)
      enabled: true           # [-]; false = every sample is used
      max_acceleration_mps2: 50.0 # plausible acceleration a_max [m/s^2]; bound = a_max period_s^2
                              #   + 6 sqrt(6) noise_std_m = 3.35 mm at 125 Hz
      noise_std_m: 0.00001    # LVDT noise std the bound allows for [m]
      max_consecutive: 3      # refusals in a row, then the next implausible sample restarts the
                              #   velocity tracker at it with v = 0 [samples]
    # Received values beyond these are refused as bad input (counted on /diagnostics).
    input:
      max_abs_position_m: 0.1       # |x|, |xd| [m] (the muscle strokes 0.05 m)
      min_pressure_pa: -20000.0     # measured gauge pressure, lower bound [Pa] (noise at ambient)
      max_pressure_pa: 1000000.0    # measured gauge pressure, upper bound [Pa]
      max_abs_disturbance_n: 1000.0 # |d_hat| [N] (smcbndo)
