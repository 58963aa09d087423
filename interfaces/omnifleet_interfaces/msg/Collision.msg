# A contact the simulator detected between a robot's footprint and a blocked cell of the map, the
# map's edge, or another robot (simulation only: ground truth, for evaluation and tests). Published
# once per contact when it begins, on /sim/collisions (transient local, the last 100 kept), by
# mock_bridge (every contact) and sim_mcu (robot against the map only). Geometry and the simulator's
# response: omnifleet_core/sim/contacts.py.
uint8 KIND_OBSTACLE=0       # a blocked cell of the map
uint8 KIND_BOUNDARY=1       # the map's edge (outside the map is blocked)
uint8 KIND_ROBOT=2          # another robot
uint8 KIND_DOCKING=3        # the robot whose latch faces `other` bumped it outside the capture envelope
builtin_interfaces/Time stamp  # the first touch, on the simulator's clock (as its ground_truth stamps)
uint8 kind
string robot                # the robot whose footprint touched
string other                # KIND_ROBOT, KIND_DOCKING: the other robot; else ''
int32 col                   # KIND_OBSTACLE: the blocked cell; KIND_BOUNDARY: the cell outside the map
int32 row                   #   (col, row); else -1, -1
float64 x_m                 # where the footprints touched, in the map frame [m]
float64 y_m
float64 relative_speed_mps  # closing speed along the contact normal at impact [m/s]
float64 depth_m             # how far the simulation step had gone in before it was cut [m]
string description          # the simulator's log line, e.g. "robot2 ran into blocked cell (1, 1) ..."
