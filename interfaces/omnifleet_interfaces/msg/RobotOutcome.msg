# One robot's outcome of a fleet action: error_code 0 = arrived; otherwise the FleetMove result codes.
string name
uint16 error_code
string error_msg
# Final pose in the map frame [m, rad].
Waypoint final_pose
