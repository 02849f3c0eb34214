# Defaults of scripts/simulate --ideal: exact state, no valve, no noise, true velocity. The top level
# holds Xing et al. 2010, section 6.1 ("paper mode" with --rate 1000, also used at any rate without
# an entry below); rates: 125.0 holds the 125 Hz tuning derived in docs/TUNING_125HZ.md (the paper's
# values leave the sampled loop unstable at 8 ms). Schema and loader: pam_controller/sim/defaults.py
# (schema_version 1; unknown keys are refused). SI units throughout.
schema_version: 1
description: "Paper values (section 6.1) for the ideal simulation; 125 Hz tuning under rates."

simulation:
  plant_rate_hz: 1000.0   # plant RK4 rate [Hz]; the controller rate must divide it
  mass_kg: 1.0            # moving mass M [kg] of plant and controller model (section 6.1)
  plant_substeps: 1       # RK4 substeps per plant step [-]

nominal_model:            # the controllers' model (pam_controller.nominal.NominalModel)
  k_model: paper          # paper | continuous: K break at 248.3 kPa, or where the K lines cross
  tie_rule: measured      # measured | lower: K branch when both/neither candidate fits

velocity_estimator:
  bandwidth_hz: 10.0      # alpha-beta tracker [Hz]; hardware mode only (ideal uses the true x')

observer:                 # eq. 30 (smcbndo); the paper gives no values
  c1_n_per_m: 1.0         # c1 [N/m]; cancels out of d_hat (shifts z only)
  c2_ns_per_m: 30.0       # c2 [N s/m]; bandwidth c2/M = 30 rad/s (observer.py)

# SmcParams per scenario. boundary_layer_mps is Gamma in m/s: the paper's Gamma read as m/s
# (pam_controller.smc.PAPER_GAMMA_UNIT_MPS = 1). F* = f_star_fraction |f_hat|,
# Dmax = d_max_fraction |d_hat|.
smc:
  step:                      # section 6.1 steps
    lambda_per_s: 150.0      # lambda [1/s]
    boundary_layer_mps: 2.0  # Gamma [m/s]
    eta_mps2: 0.2            # eta [m/s^2]
    f_star_fraction: 0.3     # F*/|f_hat| [-]
    b_star: 0.3              # B* [-]
  sine:                      # section 6.1 sine, eq. 45 (Fig. 11)
    lambda_per_s: 150.0
    boundary_layer_mps: 10.0
    eta_mps2: 0.2
    f_star_fraction: 0.5
    b_star: 0.5
  exercise:                  # no paper values: the sine's (a tracking task too)
    lambda_per_s: 150.0
    boundary_layer_mps: 10.0
    eta_mps2: 0.2
    f_star_fraction: 0.5
    b_star: 0.5

smcbndo:
  step:
    lambda_per_s: 150.0
    boundary_layer_mps: 2.0
    eta_mps2: 0.2
    f_star_fraction: 0.3
    b_star: 0.3
    d_max_fraction: 0.1      # Dmax/|d_hat| [-]
  sine:
    lambda_per_s: 150.0
    boundary_layer_mps: 10.0
    eta_mps2: 0.2
    f_star_fraction: 0.5
    b_star: 0.5
    d_max_fraction: 0.1
  exercise:
    lambda_per_s: 150.0
    boundary_layer_mps: 10.0
    eta_mps2: 0.2
    f_star_fraction: 0.5
    b_star: 0.5
    d_max_fraction: 0.1

# PidParams per scenario (not in the paper); empty = PidParams defaults. dt_s comes from --rate.
pid:
  step: {}
  sine: {}
  exercise: {}

# --- 125 Hz (scripts/simulate --ideal --rate 125): docs/TUNING_125HZ.md, scripts/tune_125hz.py -----
# Sections here replace the ones above at that rate. Design (one set for all scenarios):
# F* = max(0.1 |f_hat|, 150 m/s^2), B* = 0.1 keep k/Gamma nearly constant over the stroke (the
# paper's F* = 0.3 |f_hat| varies k five-fold, and the sampled loop needs dt (lambda + k/Gamma) < 2
# at the largest k); lambda and Gamma from the spectral radius of the linearised sampled loop
# (plant + ZOH + observer), robust over C1-C3 and 100 plants within +-20 %; the observer's
# bandwidth is raised to 200 rad/s (exact discretisation, a dt = 1.6 < pi); the clamp to 450 kPa
# (plants within +-20 % need up to 380 kPa at 30 mm); break_aware: the command at the K break
# (pam_controller.smc; SMCBNDO with gap_lookahead: the look-ahead, TUNING_125HZ.md section 6).
rates:
  125.0:
    observer:
      c1_n_per_m: 1.0
      c2_ns_per_m: 200.0     # c2 [N s/m]: bandwidth c2/M = 200 rad/s
    smc:
      step: &smc_ideal_125_set
        lambda_per_s: 120.0      # lambda [1/s]
        boundary_layer_mps: 3.0  # Gamma [m/s]
        eta_mps2: 0.2            # eta [m/s^2]
        f_star_fraction: 0.1     # F*/|f_hat| [-]
        f_star_floor_mps2: 150.0 # F* >= 150 m/s^2
        b_star: 0.1              # B* [-]
        max_pressure_pa: 450000.0
        break_aware: true
      sine: *smc_ideal_125_set
      exercise: *smc_ideal_125_set
    smcbndo:
      step: &smcbndo_ideal_125_set
        lambda_per_s: 100.0      # lambda [1/s]
        boundary_layer_mps: 4.0  # Gamma [m/s]
        eta_mps2: 0.2            # eta [m/s^2]
        f_star_fraction: 0.1     # F*/|f_hat| [-]
        f_star_floor_mps2: 150.0 # F* >= 150 m/s^2
        b_star: 0.1              # B* [-]
        d_max_fraction: 0.1      # Dmax/|d_hat| [-]
        max_pressure_pa: 450000.0
        break_aware: true
        gap_lookahead: true      # look-ahead command in the K gap (TUNING_125HZ.md section 6)
      sine: *smcbndo_ideal_125_set
      exercise: *smcbndo_ideal_125_set
    pid:
      step:                      # no feed-forward: no overshoot on the ideal step
        kp_pa_per_m: 2.0e+6
        ki_pa_per_m_s: 2.0e+7
        kd_pa_s_per_m: 4.0e+4
        feedforward: false
        max_pressure_pa: 450000.0
      sine: &pid_ideal_125_track
        kp_pa_per_m: 3.0e+6
        ki_pa_per_m_s: 8.0e+7
        kd_pa_s_per_m: 3.0e+4
        max_pressure_pa: 450000.0
      exercise: *pid_ideal_125_track
