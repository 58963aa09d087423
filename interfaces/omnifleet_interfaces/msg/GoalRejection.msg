# Published by an action server on <action_name>/rejections when its goal callback rejects a goal,
# because a ROS 2 goal response carries no reason. Clients match goal_id with the goal they sent.
unique_identifier_msgs/UUID goal_id
string action_name
# Which goal field was wrong and why, e.g. "waypoints[2].x: not a finite number (nan)".
string reason
