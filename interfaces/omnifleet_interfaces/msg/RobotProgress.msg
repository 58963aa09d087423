# One robot's state during a fleet action.
string STATE_PLANNING=planning
string STATE_WAITING=waiting        # held: the next cell is not yet released by the robots planned before it
string STATE_MOVING=moving
string STATE_ARRIVED=arrived
string STATE_UNRESPONSIVE=unresponsive
string STATE_FAILED=failed
string name
string state
# Fraction of the planned path completed, 0..1.
float64 progress
# Index of the last plan step reached and the number of steps of the plan.
uint32 step
uint32 steps
# Current pose in the map frame [m, rad].
Waypoint pose
