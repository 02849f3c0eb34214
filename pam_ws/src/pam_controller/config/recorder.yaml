# Parameters of recorder_node (pam_controller/recorder_node.py): records the graph to a rosbag2 bag
# (pam_model/bag_io.py). ROS 2 params-file format. Load with
#   ros2 run pam_controller recorder_node --ros-args --params-file config/recorder.yaml
/**:
  ros__parameters:
    output_dir: runs          # directory the bag is created in (relative: to the working directory)
    bag_name: ""              # bag directory name; "" = pam_YYYYmmdd_HHMMSS (suffixed _1.. if taken)
    storage: mcap             # mcap | sqlite3
    topics: ["all"]           # ["all"] = every topic in 'namespaces' + /diagnostics, or a list of names
    namespaces: [""]          # namespaces for ["all"]; [""] or [] = the node's own namespace, "/" = all
    rescan_period_s: 0.2      # graph re-scan period for new topics [s]
    queue_depth: 1000         # keep-last depth of each recording subscription [messages]
    flush_period_s: 1.0       # a received message is in the file within this [s]: what SIGKILL loses
