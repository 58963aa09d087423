"""Fleet path planning on 4-connected grids (pure Python, no ROS).

Entry point for the fleet planner node::

    from omnifleet_core.planning import load_map, plan_paths, PlanningError

    grid = load_map('warehouse.yaml').inflated(robot_radius_m=0.15)   # or Grid.from_occupancy(...)
    starts = [grid.world_to_cell(x, y) for (x, y) in robot_positions_m]
    result = plan_paths(grid, starts, goals, algorithm='auto', time_limit_s=2.0)
    if result.solved:
        waypoints_m = [grid.path_to_world(p) for p in result.paths]   # cell centres, one per timestep

Conventions:
- A cell is ``(col, row)`` = ``(x, y)``; row 0 is the first row of the map file. The centre of a cell
  is at ``((col + 0.5) * s, (row + 0.5) * s)`` metres in the map frame (``Grid.cell_to_world``).
- ``plan_paths(grid, starts, goals, algorithm=..., time_limit_s=..., seed=0) -> PlanResult``. A path
  is one cell per timestep from t=0 (all robots start together), waits included, ending at the robot's
  final arrival at its goal; the robot stays at its goal afterwards. Consecutive cells are equal (wait)
  or 4-neighbours. No two robots share a cell at a timestep or swap cells in one step.
- Bad requests raise :class:`PlanningError` with ``.robot`` (index) and ``.problem`` (:class:`Problem`).
  Running out of time returns ``PlanResult(solved=False, message=...)``; nothing hangs.
- :func:`check_plan` / :func:`plan_violations` independently validate any plan.
"""
from .api import DEFAULT_ALGORITHM, Algorithm, PlanResult, plan_paths, trim_path
from .astar import astar, manhattan
from .distance import DistanceCache, bfs_distances, connected_components, sum_of_costs_lower_bound
from .errors import PlanningError, Problem, check_request
from .grid import (DEFAULT_CELL_SIZE_M, Cell, Grid, MapFormatError, load_map, load_movingai_map,
                   load_nav2_map, parse_movingai_map, save_nav2_map)
from .scenario import ScenarioAgent, load_scenario
from .validate import InvalidPlan, check_plan, plan_violations

__all__ = [
    'Algorithm', 'Cell', 'DEFAULT_ALGORITHM', 'DEFAULT_CELL_SIZE_M', 'DistanceCache', 'Grid',
    'InvalidPlan', 'MapFormatError', 'PlanResult', 'PlanningError', 'Problem', 'ScenarioAgent', 'astar',
    'bfs_distances', 'check_plan', 'check_request', 'connected_components', 'load_map',
    'load_movingai_map', 'load_nav2_map', 'load_scenario', 'manhattan', 'parse_movingai_map',
    'plan_paths', 'plan_violations', 'save_nav2_map', 'sum_of_costs_lower_bound', 'trim_path',
]
