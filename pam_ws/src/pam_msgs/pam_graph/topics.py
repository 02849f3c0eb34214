"""Topic and service names of one actuator chain, relative to the node namespace (e.g. ``/thumb``).

Rates are nominal; units are those of the message fields. The README's topic table mirrors
this file.
"""

#: pam_msgs/PressureCommand, 125 Hz: controller -> EPV (gauge pressure command, Pa).
PRESSURE_COMMAND = "pressure_command"
#: sensor_msgs/FluidPressure, 125 Hz: pressure sensor -> observer, controller (Pa).
PRESSURE = "pressure"
#: header.frame_id of every sensor_msgs/FluidPressure of pam_ws (PRESSURE, SIM_MUSCLE_PRESSURE):
#: fluid_pressure is a *gauge* pressure (Pa above ambient), although sensor_msgs documents an
#: absolute one. A driver of the real sensor publishes gauge pressure with this frame_id.
GAUGE_PRESSURE_FRAME_ID = "gauge"
#: pam_msgs/Position, 125 Hz (1250 Hz for identification): LVDT -> observer, controller (m).
POSITION = "position"
#: pam_msgs/TrackingReference, 125 Hz: reference generator -> controller (m, m/s, m/s^2).
REFERENCE = "reference"
#: pam_msgs/DisturbanceEstimate, 125 Hz: observer -> controller (N).
DISTURBANCE_ESTIMATE = "disturbance_estimate"
#: pam_msgs/ControllerState, 125 Hz: controller -> logging.
CONTROLLER_STATE = "controller_state"

#: Simulation-only topics (what a real rig has as physics, not as messages).
#: sensor_msgs/FluidPressure: simulated EPV -> simulated plant, the pressure inside the muscle (Pa).
SIM_MUSCLE_PRESSURE = "sim/muscle_pressure"
#: pam_msgs/PlantState: simulated plant ground truth -> sensors, logging (evaluation only).
SIM_PLANT_STATE = "sim/plant_state"
#: pam_msgs/LoadCommand: change the simulated load mass (kg) while running (identification).
SIM_LOAD_COMMAND = "sim/load_command"

#: pam_msgs/ExperimentMarker: identification segment markers.
EXPERIMENT_MARKER = "experiment/marker"

#: pam_msgs/SafetyState, latched: e-stop / armed state of the chain (safety_node, on every change
#: and as a 1 Hz heartbeat).
SAFETY_STATE = "safety/state"
#: pam_msgs/SetEStop service: engage (vent at once, keep venting) or release the e-stop.
ESTOP_SERVICE = "safety/set_estop"
#: std_srvs/Trigger service of the safety supervisor: arm (or re-arm after a latched fault) the
#: chain; refused while the e-stop is engaged or the controller reports stale inputs.
ARM_SERVICE = "safety/arm"

#: diagnostic_msgs/DiagnosticArray, absolute by ROS convention, 1 Hz.
DIAGNOSTICS = "/diagnostics"
