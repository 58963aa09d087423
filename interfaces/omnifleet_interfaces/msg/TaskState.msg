# One task of the task dispatcher's queue (omnifleet_core.fleet.tasks), on /fleet/tasks.
string id                 # the ExecuteTask goal id (hex)
string name
# queued, assigned, to_pickup, loaded, to_dropoff, delivered, failed, canceled
string state
string[] robots
Waypoint pickup
Waypoint dropoff
int32 priority
float64 earliest_start_s
bool needs_pair
uint32 attempts
# Why it was re-queued, failed or canceled.
string detail
# Seconds since it was accepted.
float64 age_s
