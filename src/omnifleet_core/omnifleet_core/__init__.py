"""omnifleet_core: the pure-Python core of omnifleet (no rclpy import anywhere in this package).

Units are SI (metres, radians, seconds) and frames follow REP-103/105: body frame x forward, y left,
z up; yaw counter-clockwise; the map frame is the warehouse grid's frame.
"""
