# Parameters of safety_node (pam_controller/safety_node.py): the safety supervisor of one chain
# (e-stop, arming, safety/state). ROS 2 params-file format; every value states its unit. Load with
#   ros2 run pam_controller safety_node --ros-args -r __ns:=/thumb --params-file config/safety.yaml
/**:
  ros__parameters:
    start_armed: false            # armed from the start [-]; false: arm with the safety/arm service
                                  # (scripts/run.sh's start-up probe calls it once the graph is up)
    heartbeat_period_s: 1.0       # safety/state is republished this often [s]
    controller_timeout_s: 0.5     # arming refused when no controller_state for this long [s]
    min_publish_interval_s: 0.1   # a change of the controller's faults alone: at most this often [s]
