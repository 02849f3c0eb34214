# Defaults of pam_hw_sim epv_node (the simulated electric proportional valve), for any namespace:
#   ros2 run pam_hw_sim epv_node --ros-args -r __ns:=/thumb --params-file epv_node.yaml
# Pressures are gauge (Pa above ambient). Every key is declared by the node with its unit and range
# (`ros2 param describe /thumb/epv <name>`); the test suite checks this file against the node.
/**:
  ros__parameters:
    rate_hz: 250.0                  # [Hz] publish rate of sim/muscle_pressure (CPU vs. accuracy: epv_node.py)
    max_pressure_pa: 450000.0       # [Pa] commands are clipped to [0, this]: the muscle's rated
                                    # pressure, the last line (docs/SAFETY.md, Limits); no controller
                                    # setting raises it
    command_timeout_s: 0.1          # [s] vent (command 0) after this long without a valid command
    safety_timeout_s: 3.5           # [s] vent and ignore commands after this long without safety/state
                                    # (once one came: supervisor lost) until one arrives again
    expected_command_rate_hz: 125.0 # [Hz] command rate checked by /diagnostics (0 = not checked)
    delay_s: 0.0                    # [s] transport delay between a command's arrival and its effect
    time_constant_s: 0.04           # [s] first-order lag of the muscle pressure
    slew_rate_pa_per_s: 5000000.0   # [Pa/s] largest |dP/dt| (choked flow through the seat)
    supply_pressure_pa: 600000.0    # [Pa] supply pressure, cap on the muscle pressure
    # Fault injection, settable while running (ros2 param set /thumb/epv fault_stuck true):
    fault_stuck: false              # muscle pressure frozen at its present value
    fault_slow_factor: 1.0          # [-] multiplies time_constant_s (1 = healthy)
