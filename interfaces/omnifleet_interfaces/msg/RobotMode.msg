# One robot's mode: what it does, and the one commander allowed to drive it (omnifleet_core.fleet.modes).
string MODE_IDLE=idle                   # anyone may command it
string MODE_UNRESPONSIVE=unresponsive   # the fleet hears nothing of it; nobody may claim it
string MODE_MOVING=moving               # it follows the fleet goal goal_id
string MODE_DOCKING=docking             # it docks to partner (dock goal goal_id)
string MODE_COUPLED=coupled             # it is latched with partner in pair
string MODE_CARRYING=carrying           # its pair moves (fleet goal goal_id)
string MODE_UNDOCKING=undocking         # it separates from partner (undock goal goal_id)
string robot
string mode
# The commander that may drive it ('' = anyone): fleet_planner or dock_coordinator. A
# NavigateWaypoints goal whose commander is not this one is rejected with the mode as the reason.
string owner
# The goal the mode serves (the action goal id in hex; '' = none).
string goal_id
string partner
string pair
# unresponsive: why.
string detail
