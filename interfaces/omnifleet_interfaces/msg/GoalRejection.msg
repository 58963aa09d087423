# Published by an action server on <action_name>/rejections when its goal callback rejects a goal,
# because a ROS 2 goal response carries no reason (and rclpy's goal callback sees no goal id).
# goal_sha256 is the hex SHA-256 of the goal's fields as canonical JSON (sorted keys; see
# omnifleet_ros.msg_yaml.goal_fingerprint), so a client matches the rejection with its goal.
string goal_sha256
string action_name
# Which goal field was wrong and why, e.g. "waypoints[2].x: not a finite number (nan)".
string reason
