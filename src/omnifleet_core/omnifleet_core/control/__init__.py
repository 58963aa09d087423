"""Waypoint-following controllers (pure Python, run at 20 Hz: read a pose, write a body twist)."""
from omnifleet_core.control.base import (ControlCommand, ControlStatus, WaypointController,
                                         controller_names, make_controller)

__all__ = ['ControlCommand', 'ControlStatus', 'WaypointController', 'controller_names',
           'make_controller']
