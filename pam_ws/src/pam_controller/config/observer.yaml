# Parameters of observer_node (pam_controller/observer_node.py): the non-linear disturbance
# observer of eq. 30. ROS 2 params-file format; every value states its unit. Load with
#   ros2 run pam_controller observer_node --ros-args --params-file config/observer.yaml
/**:
  ros__parameters:
    period_s: 0.008           # Position sample period = observer/velocity dt [s] (125 Hz)
    stale_periods: 3          # pressure older than this many periods: no estimate [periods]
    observer:
      c1_n_per_m: 1.0         # c1 of p(X) = c1 x + c2 x' [N/m]; cancels out of d_hat
      c2_ns_per_m: 30.0       # c2 [N*s/m]; c2 / model.mass_kg = bandwidth [rad/s] (30 rad/s)
      method: exact           # exact (ZOH of eq. 27's filter) | euler (eq. 30 literally)
      pressure_held: false    # f_hat, b_hat of a step on the newest pressure (ideal valve-less sim)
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
      max_abs_disturbance_n: 1000.0 # an estimate beyond this is not published; the observer restarts [N]
