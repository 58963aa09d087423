# One latched pair (two docked robots moving as one rigid body), as dock_coordinator knows it.
string name                 # the pair's namespace, '<robot_a>_<robot_b>' (/<name>/navigate_waypoints)
string robot_a
string robot_b
# robot_b's pose in robot_a's body frame while latched [m, m, rad] (the latched relative pose)
float64 b_in_a_x_m
float64 b_in_a_y_m
float64 b_in_a_theta_rad
float64 footprint_radius_m  # radius of the round footprint around the pair's reference point [m]
