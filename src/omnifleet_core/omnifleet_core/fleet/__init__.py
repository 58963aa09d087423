"""The fleet's execution logic (pure Python, no ROS): agents, scenario files, the action dependency
graph and the mission state machine the fleet_planner node drives.

    from omnifleet_core.fleet import FleetExecution, grid_planner, ExecutionParams

    mission = FleetExecution(grid, names, goal_poses, current_poses, grid_planner(grid))
    mission.plan(now)
    for cmd in mission.step(now):      # each tick
        send_navigate_goal(cmd.agent, cmd.waypoints, cmd.earliest_arrival_s)
    mission.on_pose(i, pose); mission.on_goal_answer(i, seq, accepted); mission.on_goal_result(...)
    mission.set_unresponsive(i, reason, now)

Modules: :mod:`.adg` (Hoenig et al. 2019 dependency graph), :mod:`.execution` (the mission),
:mod:`.merge` (goals at any time: a new goal merged into the running plan),
:mod:`.liveness` (unresponsive-robot detection), :mod:`.requests` (FleetMove goal checks),
:mod:`.scenario` (scenario files, default warehouse), :mod:`.agents` (robot / coupled-pair model).
"""
from .adg import AdgState, DependencyGraph, MoveAction, moves_from_path
from .agents import AgentSpec, check_name
from .execution import (AgentOutcome, AgentState, ExecutionParams, FleetExecution, GoalCommand,
                        MissionError, grid_planner)
from .liveness import Liveness
from .requests import check_move_request
from .scenario import (DEFAULT_MAP, FleetScenario, ScenarioError, default_scenario,
                       load_fleet_scenario)

__all__ = [
    'AdgState', 'AgentOutcome', 'AgentSpec', 'AgentState', 'DEFAULT_MAP', 'DependencyGraph',
    'ExecutionParams', 'FleetExecution', 'FleetScenario', 'GoalCommand', 'Liveness', 'MissionError',
    'MoveAction', 'ScenarioError', 'check_move_request', 'check_name', 'default_scenario',
    'grid_planner', 'load_fleet_scenario', 'moves_from_path',
]
