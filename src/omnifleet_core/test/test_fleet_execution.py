"""The mission state machine against a small kinematic fleet simulator: arrival, no collisions under
uneven speeds, an unresponsive robot held and re-planned around, rejoin, goals whose requests or
answers are lost, the mission time limit, bad requests, liveness."""
from __future__ import annotations

import math

import numpy as np
import pytest

from omnifleet_core.fleet import (AgentState, ExecutionParams, FleetExecution, Liveness, MissionError,
                                  check_move_request, default_scenario, grid_planner,
                                  load_fleet_scenario, ScenarioError)
from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import parse_movingai_map

FOOTPRINT_M = 0.15
DT_S = 0.05


class KinematicFleet:
    """Point robots that drive at speed * scale straight through their waypoints (no timing)."""

    def __init__(self, mission: FleetExecution, poses, speed_mps=0.25, scales=None):
        self.m = mission
        self.pose = [Pose2D(p.x, p.y, p.theta) for p in poses]
        self.goal = [None] * len(poses)     # (seq, waypoints, index)
        self.speed = speed_mps
        self.scales = [1.0] * len(poses) if scales is None else [float(s) for s in scales]
        self.dead = set()
        self.deaf = set()       # they drive the goals they get, but the mission hears none of it
        self.lose_requests = {}  # agent -> how many of its next goal requests are lost (inf: all)
        self.sent = []          # (time, agent, seq) of every goal the mission sent
        self.min_gap_m = math.inf
        self.t = 0.0

    def tick(self):
        self.t += DT_S
        for cmd in self.m.step(self.t):
            self.sent.append((self.t, cmd.agent, cmd.seq))
            if cmd.agent in self.dead:
                continue
            if self.lose_requests.get(cmd.agent, 0) > 0:
                self.lose_requests[cmd.agent] -= 1      # neither the goal nor an answer arrives
                continue
            self.goal[cmd.agent] = [cmd.seq, list(cmd.waypoints), 0]
            if cmd.agent not in self.deaf:
                self.m.on_goal_answer(cmd.agent, cmd.seq, True)
        for i, g in enumerate(self.goal):
            if i in self.dead or g is None:
                continue
            seq, wps, k = g
            x, y, th = wps[k]
            p = self.pose[i]
            d = math.hypot(x - p.x, y - p.y)
            step = self.speed * self.scales[i] * DT_S
            if d <= step:
                self.pose[i] = Pose2D(x, y, th)
                if k + 1 == len(wps):
                    self.goal[i] = None
                    if i not in self.deaf:
                        self.m.on_pose(i, self.pose[i])
                        self.m.on_goal_result(i, seq, True)
                    continue
                g[2] = k + 1
            else:
                self.pose[i] = Pose2D(p.x + (x - p.x) * step / d, p.y + (y - p.y) * step / d, th)
        for i in range(len(self.pose)):
            if i not in self.dead and i not in self.deaf:
                self.m.on_pose(i, self.pose[i])
        for i in range(len(self.pose)):
            for j in range(i + 1, len(self.pose)):
                self.min_gap_m = min(self.min_gap_m, math.hypot(self.pose[i].x - self.pose[j].x,
                                                                self.pose[i].y - self.pose[j].y))

    def run(self, limit_s=600.0, on_tick=None):
        while not self.m.finished and self.t < limit_s:
            self.tick()
            if on_tick:
                on_tick(self)
        assert self.m.finished, f'mission not finished after {limit_s} s'


CORRIDOR = parse_movingai_map('type octile\nheight 3\nwidth 7\nmap\n@@@.@@@\n.......\n@@@@@@@\n',
                              cell_size_m=0.5)


def centre(grid, c, r, theta=0.0):
    x, y = grid.cell_to_world((c, r))
    return Pose2D(x, y, theta)


def mission_for(grid, starts, goals, params=ExecutionParams(follow_plan_timing=False)):
    names = [f'robot{i + 1}' for i in range(len(starts))]
    return FleetExecution(grid, names, goals, starts, grid_planner(grid, 'auto', 1.0), params)


def test_two_robots_swap_ends_of_a_corridor_with_one_pocket():
    a, b = centre(CORRIDOR, 0, 1), centre(CORRIDOR, 6, 1)
    m = mission_for(CORRIDOR, [a, b], [Pose2D(b.x, b.y, 1.0), Pose2D(a.x, a.y, -1.0)])
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, [a, b])
    fleet.run()
    assert m.error() == (MissionError.NONE, '')
    assert [o.error_code for o in m.outcomes()] == [MissionError.NONE] * 2
    assert fleet.min_gap_m > 2 * FOOTPRINT_M + 0.05
    assert math.hypot(fleet.pose[0].x - b.x, fleet.pose[0].y - b.y) < 1e-9
    assert fleet.pose[0].theta == 1.0 and fleet.pose[1].theta == -1.0


@pytest.mark.parametrize('seed', range(6))
def test_random_speeds_never_bring_two_robots_closer_than_two_radii(seed):
    scen = default_scenario(8)
    grid = scen.grid
    rng = np.random.default_rng(seed)
    starts = list(scen.robots.values())
    free = [(c, r) for r in range(grid.height) for c in range(grid.width) if grid.is_free((c, r))]
    picks = rng.choice(len(free), size=len(starts), replace=False)
    goals = [centre(grid, *free[k]) for k in picks]
    m = mission_for(grid, starts, goals, ExecutionParams(follow_plan_timing=bool(seed % 2)))
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, starts, scales=rng.uniform(0.3, 1.0, len(starts)))
    fleet.scales[0] = 0.5
    fleet.run()
    assert m.error()[0] == MissionError.NONE
    # A robot enters a cell only once the one before has reached (within arrive_radius_m) the next.
    assert fleet.min_gap_m >= 0.5 - ExecutionParams().arrive_radius_m - 1e-6
    assert fleet.min_gap_m > 2 * FOOTPRINT_M


def test_without_the_graph_the_same_missions_collide():
    """The check above can fail: executing the same plan open-loop (everyone released) collides."""
    scen = default_scenario(8)
    grid = scen.grid
    collided = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        starts = list(scen.robots.values())
        free = [(c, r) for r in range(grid.height) for c in range(grid.width) if grid.is_free((c, r))]
        goals = [centre(grid, *free[k]) for k in rng.choice(len(free), size=len(starts), replace=False)]
        m = mission_for(grid, starts, goals)
        m.plan(0.0)
        m.state.is_enabled = lambda agent, index: True
        fleet = KinematicFleet(m, starts, scales=rng.uniform(0.3, 1.0, len(starts)))
        fleet.run()
        collided += fleet.min_gap_m < 2 * FOOTPRINT_M
    assert collided >= 1


def _swap_and_cross():
    """robot1 and robot2 swap along the top aisle, robot3 crosses them from the next aisle down."""
    grid = default_scenario(1).grid
    starts = [centre(grid, 0, 0), centre(grid, 6, 0), centre(grid, 5, 2)]
    goals = [centre(grid, 6, 0), centre(grid, 0, 0), centre(grid, 8, 0)]
    params = ExecutionParams(follow_plan_timing=False, rejoin_wait_s=2.0)
    return mission_for(grid, starts, goals, params), starts


def test_an_unresponsive_robot_is_held_around_and_reported_by_name():
    m, starts = _swap_and_cross()
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, starts)
    killed_at = []

    def kill_robot2(f):
        if not killed_at and f.t > 3.0:
            f.dead.add(1)
            killed_at.append(f.t)
        if killed_at and f.t - killed_at[0] >= 1.5 and not m.agents[1].lost:
            m.set_unresponsive(1, 'no pose for 1.5 s', f.t)

    fleet.run(on_tick=kill_robot2)
    assert m.agent_state(1) is AgentState.UNRESPONSIVE
    code, msg = m.error()
    assert code == MissionError.ROBOT_UNRESPONSIVE and 'robot2 unresponsive: no pose' in msg
    outs = {o.name: o for o in m.outcomes()}
    assert outs['robot2'].error_code == MissionError.ROBOT_UNRESPONSIVE
    assert m.replans >= 1
    # The others still got where they were going (re-planned around robot2's cells)...
    assert outs['robot1'].error_code == MissionError.NONE
    assert outs['robot3'].error_code == MissionError.NONE
    # ... and never came near the stopped robot.
    assert fleet.min_gap_m > 2 * FOOTPRINT_M


def test_a_robot_that_comes_back_rejoins_the_mission():
    starts = [centre(CORRIDOR, 0, 1), centre(CORRIDOR, 6, 1)]
    goals = [centre(CORRIDOR, 6, 1), centre(CORRIDOR, 0, 1)]
    m = mission_for(CORRIDOR, starts, goals, ExecutionParams(follow_plan_timing=False, rejoin_wait_s=30))
    m.plan(0.0)
    fleet = KinematicFleet(m, starts)
    events = []

    def flap(f):
        if not events and f.t > 2.0:
            f.dead.add(0)
            m.set_unresponsive(0, 'no pose for 1.6 s', f.t)
            events.append(('lost', f.t))
        elif len(events) == 1 and f.t > 8.0 and m.replans >= 1:
            # Back once robot2 has been re-planned around it (when that comes depends on where
            # the plan has robot2 wait).
            f.dead.discard(0)
            f.goal[0] = None
            m.set_unresponsive(0, '', f.t)
            events.append(('back', f.t))

    fleet.run(on_tick=flap)
    assert len(events) == 2
    assert m.error() == (MissionError.NONE, '')
    assert m.replans >= 2          # around the lost robot, then with it back
    assert fleet.min_gap_m > 2 * FOOTPRINT_M


def test_a_robot_lost_with_a_goal_it_got_keeps_the_cells_of_that_goal():
    # robot2 got its goal (3 cells: up the cross aisle and right) but the fleet heard nothing more
    # of it and judged it unresponsive, then re-planned robot1 around it, while robot2 drove on.
    # robot1's new way must keep out of every cell robot2 had been sent into (its movement
    # authority), not only the cell it was last known in.
    grid = default_scenario(1).grid
    starts = [centre(grid, 1, 2), centre(grid, 0, 2)]
    goals = [centre(grid, 0, 0), centre(grid, 1, 0)]
    m = mission_for(grid, starts, goals, ExecutionParams(follow_plan_timing=False, rejoin_wait_s=30))
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, starts)
    fleet.deaf.add(1)
    events = []

    def answer_lost(f):
        if not events and f.t >= 1.2:
            m.set_unresponsive(1, 'no pose for 1.2 s', f.t)
            events.append(('lost', f.t))
        elif len(events) == 1 and f.t >= 1.3:
            f.deaf.discard(1)
            m.set_unresponsive(1, '', f.t)
            events.append(('back', f.t))

    fleet.run(on_tick=answer_lost)
    assert len(events) == 2 and m.replans >= 1
    assert m.error() == (MissionError.NONE, '')
    assert fleet.min_gap_m > 2 * FOOTPRINT_M, fleet.min_gap_m


def test_cancel_parks_each_moving_robot_in_one_of_its_own_cells():
    starts = [centre(CORRIDOR, 0, 1), centre(CORRIDOR, 6, 1)]
    goals = [centre(CORRIDOR, 6, 1), centre(CORRIDOR, 0, 1)]
    m = mission_for(CORRIDOR, starts, goals)
    m.plan(0.0)
    fleet = KinematicFleet(m, starts)
    while fleet.t < 3.1:
        fleet.tick()
    moving = [i for i, a in enumerate(m.agents) if a.goal_running]
    own = {i: {m.state.cell(i), m.state.next_cell(i)} for i in moving}
    commands = m.cancel()
    assert m.finished and m.error() == (MissionError.CANCELED, 'canceled')
    assert sorted(c.agent for c in commands) == moving and moving
    for c in commands:
        (x, y, _), = c.waypoints
        target = CORRIDOR.world_to_cell(x, y)
        assert target in own[c.agent]
        p = fleet.pose[c.agent]
        nearest = min(own[c.agent] - {None},
                      key=lambda cell: math.dist(CORRIDOR.cell_to_world(cell), (p.x, p.y)))
        assert target == nearest
    assert m.step(4.0) == []


def test_a_short_silence_resumes_without_re_planning():
    starts = [centre(CORRIDOR, 0, 1), centre(CORRIDOR, 6, 1)]
    goals = [centre(CORRIDOR, 6, 1), centre(CORRIDOR, 0, 1)]
    m = mission_for(CORRIDOR, starts, goals)
    m.plan(0.0)
    fleet = KinematicFleet(m, starts)
    blips = []

    def blip(f):
        if not blips and f.t > 2.0:
            m.set_unresponsive(1, 'no navigate feedback for 1.6 s', f.t)
            blips.append(f.t)
            assert m.agent_state(1) is AgentState.UNRESPONSIVE
        elif len(blips) == 1 and f.t > 2.5:
            m.set_unresponsive(1, '', f.t)
            blips.append(f.t)
            assert m.agent_state(1) is not AgentState.UNRESPONSIVE

    fleet.run(on_tick=blip)
    assert len(blips) == 2 and m.replans == 0
    assert m.error() == (MissionError.NONE, '')
    assert fleet.min_gap_m > 2 * FOOTPRINT_M


def test_a_final_goal_lost_after_the_last_cell_is_sent_again():
    start = centre(CORRIDOR, 0, 1)
    m = mission_for(CORRIDOR, [start], [centre(CORRIDOR, 1, 1, 0.5)])
    m.plan(0.0)
    (cmd,) = m.step(0.1)
    assert cmd.final
    m.on_goal_answer(0, cmd.seq, True)
    m.on_pose(0, centre(CORRIDOR, 1, 1))            # reached the cell, not yet the heading
    assert m.progress(0) == (1, 1)
    m.set_unresponsive(0, 'no navigate feedback for 1.3 s', 1.0)
    m.set_unresponsive(0, '', 1.2)                   # a short silence: carries on
    (again,) = m.step(1.3)
    assert again.final and again.seq > cmd.seq and again.waypoints[-1][2] == 0.5
    m.on_goal_answer(0, again.seq, True)
    m.on_goal_result(0, again.seq, True)
    m.step(1.4)
    assert m.finished and m.error() == (MissionError.NONE, '')


def test_planning_failure_names_the_robot():
    starts = [centre(CORRIDOR, 0, 1), centre(CORRIDOR, 6, 1)]
    m = mission_for(CORRIDOR, starts, [centre(CORRIDOR, 3, 0), centre(CORRIDOR, 3, 0)])
    assert 'robot2: goal shared with another robot' in m.plan(0.0)
    assert m.finished and m.error()[0] == MissionError.PLANNING_FAILED


def test_timed_waypoints_follow_the_plan_clock():
    starts = [centre(CORRIDOR, 0, 1)]
    m = mission_for(starts and CORRIDOR, starts, [centre(CORRIDOR, 3, 1)],
                    ExecutionParams(step_duration_s=2.0))
    m.plan(10.0)
    (cmd,) = m.step(11.0)
    assert cmd.final and cmd.through == 3
    assert [w[:2] for w in cmd.waypoints] == [(0.75, 0.75), (1.25, 0.75), (1.75, 0.75)]
    assert cmd.earliest_arrival_s == pytest.approx([1.0, 3.0, 5.0])


def test_move_requests_are_checked_field_by_field():
    grid = default_scenario(1).grid.inflated(FOOTPRINT_M)
    known = ['robot1', 'robot2', 'robot3']
    ok = [(0.25, 0.25, 0.0), (1.25, 0.25, 0.0)]

    def check(robots, goals, **kw):
        return check_move_request(robots, goals, known, grid, **kw)

    assert check(['robot1', 'robot2'], ok) is None
    assert check([], []) == 'robots: empty; name at least one robot'
    assert 'give one goal per robot' in check(['robot1'], ok)
    assert "robots[1]: 'robot1' is listed twice" in check(['robot1', 'robot1'], ok)
    assert "robots[1]: unknown robot 'robot9'" in check(['robot1', 'robot9'], ok)
    assert 'robot2 is unresponsive (no pose' in check(['robot1', 'robot2'], ok,
                                                      unresponsive={'robot2': 'no pose for 2 s'})
    assert 'busy' in check(['robot1'], ok[:1], busy=['robot1'])
    assert 'goals[1].y: not a finite number' in check(['robot1', 'robot2'], [ok[0], (1.0, math.nan, 0)])
    assert 'outside the map' in check(['robot1'], [(20.0, 1.0, 0.0)])
    assert 'which is an obstacle' in check(['robot1'], [(0.75, 0.75, 0.0)])
    assert 'also the goal of robot1' in check(['robot1', 'robot2'], [ok[0], (0.3, 0.3, 1.0)])
    assert 'occupied by robot3' in check(['robot1'], [(2.25, 0.25, 0.0)],
                                         occupied={(4, 0): 'robot3'})


def test_liveness_detects_silence_and_recovery():
    live = Liveness(timeout_s=1.5, recovery_s=1.0)
    assert live.check(0.0) == 'no pose received yet'
    for t in np.arange(0.0, 3.0, 0.02):
        live.on_pose(t)
    assert live.check(3.0) == ''
    assert live.check(4.45) == ''
    assert live.check(4.6).startswith('no pose for 1.6')
    live.on_pose(5.0)
    assert live.check(5.5) != ''               # fresh again, but not for long enough
    for t in np.arange(5.0, 6.2, 0.02):
        live.on_pose(t)
    assert live.check(6.2) == ''
    starting = Liveness(timeout_s=1.5, recovery_s=1.0)
    assert starting.check(0.0) == 'no pose received yet'
    starting.server_ready = False
    starting.on_pose(0.1)
    assert starting.check(0.1) == 'its navigate_waypoints server is not visible'
    starting.server_ready = True
    assert starting.check(0.15) == ''          # the first pose ever: responsive at once
    assert starting.check(1.9).startswith('no pose for 1.8')
    starting.on_pose(2.0)
    assert starting.check(2.0) != ''           # after a silence: the recovery time applies
    live2 = Liveness()
    live2.on_pose(0.0)
    live2.on_goal_answered(True, 0.1)
    live2.on_pose(1.7)
    assert 'no navigate feedback for 1.6' in live2.check(1.7)


def test_scenario_files(tmp_path):
    (tmp_path / 'maps').mkdir()
    (tmp_path / 'maps' / 'tiny.map').write_text('type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n')
    good = tmp_path / 'scen.yaml'
    good.write_text('map: maps/tiny.map\ncell_size_m: 0.5\nrobots:\n'
                    '  - {name: robot1, start: {x: 0.25, y: 0.25, theta: 0.0}}\n'
                    '  - {name: robot2, start: {x: 1.25, y: 0.75, theta: 1.5}}\n')
    scen = load_fleet_scenario(good)
    assert scen.robot_names() == ['robot1', 'robot2'] and scen.robots['robot2'].theta == 1.5
    assert scen.grid.width == 3
    bad = tmp_path / 'bad.yaml'
    bad.write_text('map: maps/tiny.map\nrobots:\n  - {name: robot1, start: {x: 0.75, y: 0.75}}\n')
    with pytest.raises(ScenarioError, match=r'robot1: start \(0.75, 0.75\) is in cell \(1, 1\), which is blocked'):
        load_fleet_scenario(bad)
    bad.write_text('map: maps/none.map\nrobots: []\n')
    with pytest.raises(ScenarioError, match='map:'):
        load_fleet_scenario(bad)
    bad.write_text('map: maps/tiny.map\nrobots:\n  - {name: 1robot, start: {x: 0.25, y: 0.25}}\n')
    with pytest.raises(ScenarioError, match=r'robots\[0\].name'):
        load_fleet_scenario(bad)
    assert len(default_scenario(50).robots) == 50
    with pytest.raises(ScenarioError, match='room for 175'):
        default_scenario(176)


def test_a_goal_preempted_by_another_client_fails_the_robot_with_the_reason():
    """No stuck state: the fleet's current goal ended PREEMPTED (not by the fleet, whose newer goals
    make the older ones stale): the robot fails with the reason, the mission ends."""
    start = centre(CORRIDOR, 0, 1)
    m = mission_for(CORRIDOR, [start], [centre(CORRIDOR, 3, 1)])
    m.plan(0.0)
    (cmd,) = m.step(0.1)
    m.on_goal_answer(0, cmd.seq, True)
    m.on_goal_result(0, cmd.seq, False, 'preempted by a newer goal', preempted=True)
    for k in range(5):
        assert m.step(0.2 + 0.1 * k) == []          # not re-sent: the fleet does not fight it
    assert m.finished
    code, message = m.error()
    assert code == MissionError.ROBOT_FAILED
    assert 'robot1 failed: its navigate goal was preempted by another client' in message
    assert 'preempted by a newer goal' in message


def test_a_stale_preemption_of_an_older_goal_is_ignored():
    start = centre(CORRIDOR, 0, 1)
    m = mission_for(CORRIDOR, [start], [centre(CORRIDOR, 3, 1)])
    m.plan(0.0)
    (cmd,) = m.step(0.1)
    m.on_goal_answer(0, cmd.seq, True)
    m.set_unresponsive(0, 'no navigate feedback for 1.3 s', 1.0)
    m.set_unresponsive(0, '', 1.2)
    (again,) = m.step(1.3)                            # the fleet's own newer goal
    m.on_goal_result(0, cmd.seq, False, 'preempted by a newer goal', preempted=True)
    assert not m.finished and m.agent_state(0) is AgentState.MOVING


def test_a_goal_failed_for_want_of_a_pose_waits_for_one_without_failing():
    """A paused bridge: POSE_STALE aborts and 'no pose' rejections do not use up the retries; the
    goal is sent again once the robot is heard, and the mission still succeeds."""
    start = centre(CORRIDOR, 0, 1)
    m = mission_for(CORRIDOR, [start], [centre(CORRIDOR, 2, 1)])
    m.plan(0.0)
    (cmd,) = m.step(0.1)
    m.on_goal_answer(0, cmd.seq, True)
    m.on_goal_result(0, cmd.seq, False, 'no pose for 0.51 s', transient=True)
    t = 0.2
    for _ in range(10):                               # silent: nothing is sent meanwhile
        assert m.step(t) == []
        t += 0.1
    for _ in range(ExecutionParams().max_goal_retries + 3):
        m.on_fresh_pose(0)
        (cmd,) = m.step(t)
        m.on_goal_answer(0, cmd.seq, False, 'no pose', transient=True)
        assert m.step(t + 0.05) == []
        t += 0.1
    assert not m.finished and m.agent_state(0) is not AgentState.FAILED
    m.on_fresh_pose(0)
    fleet = KinematicFleet(m, [start])
    fleet.t = t
    fleet.run()
    assert m.error() == (MissionError.NONE, '')


def test_a_mission_waits_for_a_lost_robot_that_is_heard_again():
    """Every robot lost (one paused bridge): the mission does not end rejoin_wait_s later while the
    robot is heard again (recovering); it ends once it stays silent."""
    start = centre(CORRIDOR, 0, 1)
    m = mission_for(CORRIDOR, [start], [centre(CORRIDOR, 2, 1)],
                    ExecutionParams(follow_plan_timing=False, rejoin_wait_s=1.0))
    m.plan(0.0)
    m.step(0.1)
    m.set_unresponsive(0, 'no pose for 1.3 s', 1.0)
    t = 1.0
    while t < 5.0:
        m.set_unresponsive(0, 'no pose for 1.3 s', t, recovering=t > 1.5)
        m.step(t)
        t += 0.1
    assert not m.finished
    while t < 6.5 and not m.finished:
        m.set_unresponsive(0, 'no pose for 1.3 s', t, recovering=False)
        m.step(t)
        t += 0.1
    assert m.finished and m.error()[0] == MissionError.ROBOT_UNRESPONSIVE


def test_a_result_of_a_goal_sent_before_a_re_plan_completes_nothing_of_the_new_plan():
    """Action indices are per plan. A robot held unresponsive (its goal still running on its navigate
    server, under load) is re-planned around; when it is heard again its old goal succeeds: that
    result must not complete actions of the new plan (an index past it crashed the fleet planner:
    "count: agent 1 has 0 actions, got 6"; one within it would release others into cells the robot
    has not left)."""
    m, starts = _swap_and_cross()
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, starts)
    checked = []

    def pause_robot2(f):
        if not f.dead and f.t > 1.0 and f.goal[1] is not None:
            f.dead.add(1)
            f.paused_goal = f.goal[1][0]
            m.set_unresponsive(1, 'no pose for 1.5 s', f.t)
        if f.dead and not checked and m.replans >= 1:
            before = list(m.state.completed)
            m.on_goal_result(1, f.paused_goal, True)    # it never moved, yet its old goal "succeeded"
            checked.append((before, list(m.state.completed)))

    fleet.run(on_tick=pause_robot2)
    assert checked, 'no re-plan around the paused robot'
    before, after = checked[0]
    assert after == before


def test_a_goal_whose_requests_are_lost_is_sent_again_after_the_answer_timeout():
    """A navigate goal that gets no answer (its request lost on the link: the robot never got it)
    is sent again answer_timeout_s after it went out, until one arrives; the robot was never judged
    unresponsive (its poses arrive), and the mission completes."""
    start, goal = centre(CORRIDOR, 0, 1), centre(CORRIDOR, 3, 1)
    m = mission_for(CORRIDOR, [start], [goal],
                    ExecutionParams(follow_plan_timing=False, answer_timeout_s=1.0))
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, [start])
    fleet.lose_requests[0] = 2
    fleet.run(limit_s=120.0)
    assert m.error() == (MissionError.NONE, '')
    sends = [t for t, _agent, _seq in fleet.sent]
    assert len(sends) == 3, fleet.sent
    assert sends[1] - sends[0] == pytest.approx(1.0, abs=DT_S + 1e-9)
    assert sends[2] - sends[1] == pytest.approx(1.0, abs=DT_S + 1e-9)
    assert math.hypot(fleet.pose[0].x - goal.x, fleet.pose[0].y - goal.y) < 1e-9


def test_a_late_answer_of_an_earlier_send_is_ignored():
    """Only the newest goal of an agent counts: the earlier send's acceptance (or rejection) that
    arrives after the goal was sent again neither answers the newer one nor counts as a failure."""
    start = centre(CORRIDOR, 0, 1)
    m = mission_for(CORRIDOR, [start], [centre(CORRIDOR, 3, 1)],
                    ExecutionParams(follow_plan_timing=False, answer_timeout_s=2.0))
    m.plan(0.0)
    (cmd,) = m.step(0.1)
    assert m.step(2.0) == []                          # not yet 2 s unanswered
    (again,) = m.step(2.1)
    assert again.seq > cmd.seq and again.waypoints == cmd.waypoints
    assert cmd.resent_after_s == 0.0 and again.resent_after_s == pytest.approx(2.0)
    m.on_goal_answer(0, cmd.seq, True)                # late: the newer one is still unanswered
    (third,) = m.step(4.2)
    m.on_goal_answer(0, again.seq, False, 'rejected by the navigate server')
    assert m.agents[0].retries == 0
    m.on_goal_answer(0, third.seq, True)
    assert m.step(10.0) == []                         # answered: not sent again
    assert m.agent_state(0) is AgentState.MOVING


def test_an_unanswered_goal_does_not_make_a_robot_with_fresh_poses_unresponsive():
    """Over a link losing frames in bursts a goal's request or answer waits for the next DDS
    heartbeat (3 s): the liveness verdict is on the robot's pose stream (and, once a goal is
    accepted, its feedback), not on the answer's delay."""
    live = Liveness(timeout_s=1.2, recovery_s=1.0)
    t = 0.0
    while t < 3.5:                                   # a goal sent at 0 s, answered at 3.5 s
        live.on_pose(t)
        assert live.check(t) == '', t
        t += 0.02
    live.on_goal_answered(True, t)
    while t < 5.0:
        live.on_pose(t)
        live.on_feedback(t)
        assert live.check(t) == '', t
        t += 0.02
    live.on_pose(6.3)
    assert live.check(6.3).startswith('no navigate feedback for 1.3')


def test_a_feedback_stream_stalled_on_the_link_does_not_make_the_robot_flap():
    """burst20: after the first feedback silence (the poses fresh throughout, so the verdict clears
    at the next check and the goal is sent again), the next goal's feedback stayed stalled too; judged
    again, the robot flapped unresponsive / responsive every 1.3 s for 15 s. Feedback is judged again
    only once it flows again."""
    live = Liveness(timeout_s=1.2, recovery_s=1.0)
    t = 0.0
    live.on_pose(t)
    live.on_goal_answered(True, t)
    verdicts = []
    while t < 20.0:
        t += 0.02
        live.on_pose(t)
        why = live.check(t)
        if why and (not verdicts or verdicts[-1][1] == ''):
            verdicts.append((t, why))
        elif not why and verdicts and verdicts[-1][1]:
            verdicts.append((t, ''))
            live.on_goal_answered(True, t)       # the goal sent again is accepted; no feedback
    assert [why[:20] for _t, why in verdicts] == ['no navigate feedback', '']
    live.on_feedback(t)                          # it flows again: watched again
    live.on_pose(t + 1.3)
    assert live.check(t + 1.3).startswith('no navigate feedback for 1.3')


def test_a_robot_that_moves_is_not_judged_on_its_feedback():
    """Its navigate server drives it (the one commander while the fleet moves it): a feedback
    silence says nothing then. Once it stands still as long, the silence is a verdict (a navigate
    server that died stops the robot within the bridge's command timeout)."""
    live = Liveness(timeout_s=1.2, recovery_s=1.0)
    live.on_pose(0.0)
    live.on_goal_answered(True, 0.0)
    t, x = 0.0, 0.0
    while t < 5.0:                               # 0.25 m/s, seen at the 10 Hz supervision tick
        t += 0.1
        x += 0.025
        live.on_pose(t)
        live.on_position(t, x, 0.0, 0.0)
        assert live.check(t) == '', t
    while t < 6.2:                               # stopped: the same pose, within 1 cm
        t += 0.1
        live.on_pose(t)
        live.on_position(t, x + 0.005, 0.0, 0.01)
        assert live.check(t) == '', t
    live.on_pose(6.35)
    assert live.check(6.35).startswith('no navigate feedback for 6.3')


def test_a_mission_past_its_time_limit_fails_naming_each_robot_not_arrived_and_why():
    """robot1's goals never reach it (every request lost, its poses still arrive); robot2 moves at a
    fifth of the planned speed. Past mission_time_factor x the planned duration + the margin the
    mission ends: robot1 failed, its goal unanswered; robot2 failed while moving, parked at the
    centre of one of its own cells; the message names both."""
    grid = default_scenario(1).grid
    starts = [centre(grid, 0, 2), centre(grid, 0, 0)]
    goals = [centre(grid, 1, 2), centre(grid, 8, 0)]
    params = ExecutionParams(follow_plan_timing=False, answer_timeout_s=1.0,
                             mission_time_factor=1.5, mission_time_margin_s=2.0)
    m = mission_for(grid, starts, goals, params)
    assert m.plan(0.0) == ''
    planned = max(acts[-1].time + 1 for acts in m.graph.actions) * params.step_duration_s
    fleet = KinematicFleet(m, starts, scales=[1.0, 0.2])
    fleet.lose_requests[0] = math.inf
    fleet.run(limit_s=200.0)
    assert fleet.t == pytest.approx(1.5 * planned + 2.0, abs=DT_S + 1e-9)
    code, message = m.error()
    assert code == MissionError.ROBOT_FAILED
    assert message.startswith('time limit passed with 2 of 2 robot(s) not arrived: ')
    limit = f'{1.5 * planned + 2.0:.0f} s (1.5 x the planned {planned:.1f} s + 2 s)'
    outs = {o.name: o.error_msg for o in m.outcomes()}
    assert outs['robot1'].startswith(f'robot1 failed: not arrived within the time limit of {limit}: '
                                     f'its navigate goal not answered for ')
    assert outs['robot2'].startswith(f'robot2 failed: not arrived within the time limit of {limit}: '
                                     f'moving; ')
    assert all(o in message for o in outs.values())
    # robot2 was sent to the centre of the cell it left or of the one it was driving into.
    park = fleet.goal[1][1]
    assert len(park) == 1
    cells = {m.state.cell(1), m.state.next_cell(1)}
    assert grid.world_to_cell(park[0][0], park[0][1]) in cells
    assert (park[0][0], park[0][1]) == grid.cell_to_world(grid.world_to_cell(park[0][0], park[0][1]))


def test_execution_params_refuse_bad_supervision_values():
    for kwargs, name in (({'answer_timeout_s': 0.0}, 'answer_timeout_s'),
                         ({'mission_time_factor': 0.5}, 'mission_time_factor'),
                         ({'mission_time_margin_s': -1.0}, 'mission_time_margin_s'),
                         ({'mission_time_margin_s': math.inf}, 'mission_time_margin_s')):
        with pytest.raises(ValueError, match=name):
            ExecutionParams(**kwargs)


def test_a_goal_walled_off_by_robots_outside_the_plan_says_so_and_is_transient():
    """robot2 stands in the corridor (outside the plan): robot1 has no way through it now, which is
    not the map's fault; the error says so, and the task runner retries it after a back-off
    (fleet/task_run.TRANSIENT_FAILURES) rather than failing the task. Off the map's reach, the
    error stays 'goal unreachable'."""
    from omnifleet_core.fleet.task_run import TRANSIENT_FAILURES
    m = mission_for(CORRIDOR, [centre(CORRIDOR, 0, 1)], [centre(CORRIDOR, 6, 1)])
    m.static_blocked = {(3, 1)}
    error = m.plan(0.0)
    assert error == ('robot1: no path to its goal (6, 1) around the robots standing outside the '
                     'plan (the map has one)')
    assert any(t in error for t in TRANSIENT_FAILURES)
    walled = parse_movingai_map('type octile\nheight 1\nwidth 5\nmap\n..@..\n', cell_size_m=0.5)
    m = mission_for(walled, [centre(walled, 0, 0)], [centre(walled, 4, 0)])
    m.static_blocked = {(1, 0)}
    assert m.plan(0.0).startswith('robot1: goal unreachable from the start')


def test_a_robot_sent_back_to_centre_completes_nothing_before_it_gets_there():
    """Robot 1 leads down the corridor, robot 2 follows into the cell robot 1 leaves. Robot 1 stops
    (its goal aborted for want of a pose) 0.10 m short of its next cell, its last poses unheard; its
    goal is sent again from off-centre, so it first drives back to the centre of the cell it left,
    which is robot 2's next cell. Robot 1's next poses (near its next cell) must not complete its move
    and release robot 2 into that cell while robot 1 drives back into it (on DDS: the supervision
    test's bridge kill, robots 0.30 m apart on ground truth)."""
    starts = [centre(CORRIDOR, 2, 1), centre(CORRIDOR, 3, 1)]
    goals = [centre(CORRIDOR, 0, 1), centre(CORRIDOR, 1, 1)]
    m = mission_for(CORRIDOR, starts, goals)
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, starts)
    stop_x = centre(CORRIDOR, 1, 1).x + 0.10
    while fleet.pose[0].x > stop_x:
        if fleet.pose[0].x < stop_x + 0.15:
            fleet.deaf.add(0)           # its last poses before the stop are not heard
        fleet.tick()
        assert fleet.t < 30
    seq = fleet.goal[0][0]
    fleet.goal[0] = None                # stopped where it stands
    fleet.deaf.clear()
    assert m.state.completed[0] == 0
    m.on_goal_result(0, seq, False, 'no pose for 0.51 s', transient=True)
    m.on_fresh_pose(0)
    fleet.run()
    assert m.error() == (MissionError.NONE, '')
    assert fleet.min_gap_m > 2 * FOOTPRINT_M, fleet.min_gap_m


def test_a_re_plan_around_a_robot_lost_between_two_cells_keeps_off_both():
    """The supervision tests' paused bridge (warehouse map, top aisle): robot 2 leads, robot 1
    follows; robot 2 stops 0.2 m into its move (its goal aborted for want of a pose) and is lost;
    robot 1 is heard again first, and the fleet re-plans it around robot 2. Robot 2's footprint
    reaches into the cell it was moving into, robot 1's goal: the re-plan must keep off every cell
    robot 2 may stand in, not only the one it left (on DDS robot 1 drove a 12-cell detour to its
    goal and touched robot 2 there)."""
    grid = default_scenario(2).grid
    starts = [centre(grid, 0, 0), centre(grid, 1, 0)]
    goals = [centre(grid, 2, 0), centre(grid, 3, 0)]
    m = mission_for(grid, starts, goals)
    assert m.plan(0.0) == ''
    fleet = KinematicFleet(m, starts)
    while fleet.pose[1].x < starts[1].x + 0.2:
        fleet.tick()
        assert fleet.t < 30
    for i in (0, 1):                          # the bridge stops: both stand, their goals abort
        if fleet.goal[i] is not None:
            seq = fleet.goal[i][0]
            fleet.goal[i] = None
            m.on_goal_result(i, seq, False, 'no pose for 0.54 s', transient=True)
        m.set_unresponsive(i, 'no pose for 1.3 s', fleet.t)
    fleet.dead.add(1)                         # robot 2 stays unheard
    m.set_unresponsive(0, '', fleet.t)
    m.on_fresh_pose(0)
    fleet.run()
    assert m.replans >= 1
    assert fleet.min_gap_m > 2 * FOOTPRINT_M, fleet.min_gap_m
