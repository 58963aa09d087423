"""Every test here fails on a collision in simulation it did not expect (omnifleet_ros.pytest_collisions)."""
from omnifleet_ros.pytest_collisions import *  # noqa: F401,F403
