# A pose to visit, in the map frame (REP-105): x, y in metres, theta (yaw about +z, counter-clockwise) in radians.
float64 x
float64 y
float64 theta
