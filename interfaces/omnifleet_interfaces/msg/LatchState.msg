# Simulation diagnostics of one robot's docking latch, published by mock_bridge on <robot>/latch_state
# (every step while armed or engaged, else at 1 Hz). The latch itself is commanded through the
# <robot>/latch service (std_srvs/SetBool) and sensed on <robot>/latch_engaged (std_msgs/Bool), the
# same on hardware (serial_bridge) and in simulation; hardware has no bump sensing.
string peer                 # the robot the latch faces or holds ('' = none)
uint8 mode                  # Dock.action MODE_* of that contact geometry
bool armed                  # the actuator is told to engage at contact
bool engaged                # the latch holds the peer
uint32 bumps                # contacts without engagement since the bridge started
string last_bump_reason     # why the last contact did not engage, e.g. "lateral error +6.1 mm (limit 5 mm)"
# The latched pair's RMS disagreement of the six commanded wheel speeds with the rigid constraint over
# the last step [rad/s] (0 when not latched).
float64 fight_rad_s
