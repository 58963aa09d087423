# Every robot's mode, published by the fleet planner on /fleet/robot_modes (transient local, depth 1)
# whenever one changes: the one source of truth of who commands each robot.
builtin_interfaces/Time stamp
RobotMode[] robots
