"""Fleet path planning on 4-connected grids (no ROS; hot loops in the compiled core, :mod:`.native`).

The fleet planner node calls one function::

    from omnifleet_core.planning import Grid, PlanningError, load_map, plan_paths

    grid = load_map('warehouse.yaml')                      # Nav2 yaml+pgm or MovingAI .map
    # or, from a nav_msgs/OccupancyGrid msg whose origin is (0, 0):
    # grid = Grid.from_occupancy(msg.info.width, msg.info.height, msg.data, msg.info.resolution)
    grid = grid.inflated(robot_radius_m=0.15, clearance_m=0.02)  # cells where the robot disc fits
    starts = [grid.world_to_cell(x, y) for (x, y) in robot_xy_m]   # map frame [m] -> (col, row)
    goals = [grid.world_to_cell(x, y) for (x, y) in goal_xy_m]
    try:
        result = plan_paths(grid, starts, goals, algorithm='auto', time_limit_s=2.0)
    except PlanningError as err:      # err.robot (index or None), err.problem (Problem), str(err)
        ...reject the goal with str(err)...
    if result.solved:
        timed_xy_m = [grid.path_to_world(p) for p in result.paths]  # cell centres, one per timestep

``plan_paths(grid, starts, goals, algorithm='auto', time_limit_s=10.0, seed=0, refine_time_s=0.0,
distance_cache=None) -> PlanResult``

- ``grid``: :class:`Grid`; ``starts``, ``goals``: one cell ``(col, row)`` = ``(x, y)`` per robot (ints).
- ``algorithm`` (:class:`Algorithm` or its value): ``'paper'`` the seed report's prioritized planner
  (closest robot first, space-time A*); ``'sipp'`` prioritized planning with safe-interval path planning
  and priority restarts until the time limit; ``'lacam'`` LaCAM*/PIBT configuration search in the
  compiled core (complete); ``'auto'`` (default) sipp for 70 % of the time, then lacam.
- ``time_limit_s`` [s]: wall-clock bound on the whole call (nothing runs past it by more than one search
  step). ``refine_time_s`` [s]: after the first plan, up to this long (within the limit) of
  improvement of its sum of costs (LaCAM* and refinement in the core for ``'lacam'``, LNS otherwise).
  ``seed``: for the randomized parts (results are reproducible, except a ``'lacam'`` plan refined for
  ``refine_time_s`` > 0: its search and refinement take turns by time).
  Keep the same ``grid`` object between calls (its neighbour table is cached) and pass
  ``distance_cache=DistanceCache(grid)`` (kept too) to reuse the BFS tables of goals seen before.
- Result (:class:`PlanResult`): ``solved``; ``paths[i]`` = robot i's cells, one per timestep from t = 0
  (all robots start together), waits included (a repeated cell), ending at the robot's final arrival at
  its goal, after which it stays there; consecutive cells are equal or 4-neighbours; no two robots share
  a cell at a timestep or swap cells in one step. ``sum_of_costs`` = sum of (len(path) - 1),
  ``makespan`` = max of them [timesteps]; ``runtime_s``; ``message`` when not solved; ``stats``.
- Bad requests raise :class:`PlanningError` naming the robot (``.robot``) and the problem
  (``.problem``: start/goal outside the map or on an obstacle, shared start or goal, goal unreachable,
  bad request). Running out of time is not an error: ``solved=False`` with a message.

Grid conventions (:mod:`.grid`): row 0 is the first row of the map file; the centre of cell (col, row)
is at ((col + 0.5) * s, (row + 0.5) * s) m in the map frame, s = ``grid.cell_size_m`` (0.5 m default for
MovingAI maps, the yaml resolution for Nav2 maps); ``cell_to_world``, ``world_to_cell``,
``path_to_world`` convert. One timestep is one cell of travel: the node chooses its duration
(e.g. s / v_max) when it turns paths into timed waypoints.

Checking: :func:`check_plan` / :func:`plan_violations` (:mod:`.validate`) validate any plan
independently of the planners. Pictures: :func:`omnifleet_core.planning.figure.plot_plan`.
Benchmark: ``bench/mapf.py`` (results in bench/RESULTS.md, section mapf).

Lifelong planning (agents get a new errand as they reach the old one): :mod:`.lifelong`
(``LifelongPlanner.step(positions, goals, deadline) -> next cells``, one-step PIBT; ``run_lifelong`` for
League of Robot Runners instances), :mod:`.allocation` (``fixed`` and ``free`` task assignment),
:mod:`.lifelong_check` (independent validator of a run). Command line ``omnifleet lifelong``, benchmark
``bench/lifelong.py`` (section lifelong).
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
