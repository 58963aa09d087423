# A floor code seen by the robot's downward camera (simulated by mock_bridge; a camera driver on
# hardware). Codes sit at the grid cell centres ((col + 0.5) s, (row + 0.5) s) of the map frame,
# axes along the map's; (col, row) names the code.

# When the camera frame was taken (the sighting arrives later: the filter applies it at this time).
builtin_interfaces/Time stamp
int32 col
int32 row
# The robot's pose (base_link) in the code's frame [m, m, rad].
float64 x_m
float64 y_m
float64 theta_rad
