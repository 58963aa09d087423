"""Robot modes (omnifleet_core.fleet.modes): one owner per robot, explicit transitions, reasons."""
from __future__ import annotations

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from omnifleet_core.fleet.modes import DOCKER, FLEET, Mode, ModeBoard, ModeError, RobotMode

ROBOTS = ['robot1', 'robot2', 'robot3']
GOAL = '1a2b3c4d5e6f77889900aabbccddeeff'


def test_a_new_board_is_idle_and_anyone_commands():
    board = ModeBoard(ROBOTS)
    assert [m.mode for m in board.modes()] == [Mode.IDLE] * 3
    for commander in ('', FLEET, DOCKER):
        assert board.refuses('robot1', commander) is None
    assert 'not a robot of the fleet' in board.refuses('robot9', '')


def test_a_docking_robot_refuses_everyone_but_the_docker_with_the_reason():
    board = ModeBoard(ROBOTS)
    board.claim(['robot3', 'robot2'], DOCKER, Mode.DOCKING, GOAL,
                partner={'robot2': 'robot3', 'robot3': 'robot2'})
    reason = board.refuses('robot2', '')
    assert reason.startswith('robot2 is docking to robot3 (dock goal 1a2b3c4d)'), reason
    assert 'dock_coordinator' in reason
    assert board.refuses('robot2', FLEET).startswith('robot2 is docking to robot3')
    assert board.refuses('robot2', DOCKER) is None
    assert board.refuses('robot1', '') is None
    # The fleet cannot claim it either; nothing changes.
    with pytest.raises(ModeError, match='robot2 is docking to robot3'):
        board.claim(['robot1', 'robot2'], FLEET, Mode.MOVING, 'ff' * 16)
    assert board['robot1'].mode is Mode.IDLE


def test_the_dock_lifecycle_and_its_refused_shortcuts():
    board = ModeBoard(ROBOTS)
    partner = {'robot1': 'robot2', 'robot2': 'robot1'}
    board.claim(['robot1', 'robot2'], DOCKER, Mode.DOCKING, GOAL, partner=partner)
    with pytest.raises(ModeError, match='needs the pair'):
        board.claim(['robot1', 'robot2'], DOCKER, Mode.COUPLED, GOAL, partner=partner)
    board.claim(['robot1', 'robot2'], DOCKER, Mode.COUPLED, GOAL, partner=partner,
                pair='robot1_robot2')
    assert board['robot2'].describe() == 'robot2 is coupled to robot1 in the pair robot1_robot2'
    with pytest.raises(ModeError, match='undock it first'):
        board.release(['robot1'], DOCKER)
    with pytest.raises(ModeError, match='cannot become docking from coupled'):
        board.claim(['robot1'], DOCKER, Mode.DOCKING, GOAL, partner=partner)
    board.claim(['robot1', 'robot2'], DOCKER, Mode.UNDOCKING, 'cd' * 16, partner=partner)
    assert board['robot1'].describe() == 'robot1 is undocking from robot2 (dock goal cdcdcdcd)'
    board.release(['robot1', 'robot2'], DOCKER)
    assert board['robot1'] == RobotMode('robot1')


def test_moving_for_the_fleet_a_newer_goal_of_the_owner_and_releases():
    board = ModeBoard(ROBOTS)
    board.claim(['robot1'], FLEET, Mode.MOVING, GOAL)
    assert board.refuses('robot1', '').startswith(
        'robot1 is moving for the fleet (fleet goal 1a2b3c4d): only the fleet_planner commands it')
    board.claim(['robot1'], FLEET, Mode.MOVING, 'ee' * 16)        # its owner's newer goal
    with pytest.raises(ModeError, match='not serving goal 1a2b3c4d'):
        board.release(['robot1'], FLEET, GOAL)                     # the older goal's release
    with pytest.raises(ModeError, match='cannot release it'):
        board.release(['robot1'], DOCKER)
    with pytest.raises(ModeError, match='cannot release it'):
        board.release(['robot1'], '')
    board.release(['robot1'], FLEET, 'ee' * 16)
    assert board['robot1'].mode is Mode.IDLE


def test_another_commander_cannot_take_a_held_robot_even_into_the_same_mode():
    board = ModeBoard(ROBOTS)
    board.claim(['robot1'], FLEET, Mode.MOVING, GOAL)
    with pytest.raises(ModeError, match='only the fleet_planner commands it now'):
        board.claim(['robot1'], 'someone', Mode.MOVING, 'ee' * 16)
    assert board['robot1'].owner == FLEET and board['robot1'].goal_id == GOAL


def test_claims_are_all_or_nothing_and_checked():
    board = ModeBoard(ROBOTS)
    board.claim(['robot2'], FLEET, Mode.MOVING, GOAL)
    version = board.version
    with pytest.raises(ModeError, match='robot2 is moving for the fleet'):
        board.claim(['robot1', 'robot2'], DOCKER, Mode.DOCKING, 'aa' * 16,
                    partner={'robot1': 'robot2', 'robot2': 'robot1'})
    assert board['robot1'].mode is Mode.IDLE and board.version == version
    with pytest.raises(ModeError, match='names its commander'):
        board.claim(['robot1'], '', Mode.MOVING)
    with pytest.raises(ModeError, match="'idle' cannot be claimed"):
        board.claim(['robot1'], FLEET, Mode.IDLE)
    with pytest.raises(ModeError, match='named twice'):
        board.claim(['robot1', 'robot1'], FLEET, Mode.MOVING)
    with pytest.raises(ModeError, match='not a robot of the fleet'):
        board.claim(['robot9'], FLEET, Mode.MOVING)
    with pytest.raises(ModeError, match='needs the partner of robot1'):
        board.claim(['robot1'], DOCKER, Mode.DOCKING)
    with pytest.raises(ValueError):
        board.claim(['robot1'], FLEET, 'flying')


def test_unresponsive_idle_robots_cannot_be_claimed_and_come_back():
    board = ModeBoard(ROBOTS)
    board.set_responsive('robot1', 'no pose for 1.3 s')
    assert board['robot1'].describe() == 'robot1 is unresponsive (no pose for 1.3 s)'
    with pytest.raises(ModeError, match='robot1 is unresponsive'):
        board.claim(['robot1'], FLEET, Mode.MOVING, GOAL)
    version = board.version
    board.set_responsive('robot1', 'no pose for 1.4 s')          # no change of mode: no new version
    assert board.version == version
    board.set_responsive('robot1', '')
    assert board['robot1'].mode is Mode.IDLE
    # A robot moving for the fleet keeps its owner when it goes silent (the fleet deals with it).
    board.claim(['robot2'], FLEET, Mode.MOVING, GOAL)
    board.set_responsive('robot2', 'no pose')
    assert board['robot2'].mode is Mode.MOVING


def test_adopt_takes_idle_robots_into_a_mode_another_source_reports():
    board = ModeBoard(ROBOTS)
    with pytest.raises(ModeError, match='cannot become coupled from idle'):
        board.claim(['robot1', 'robot2'], DOCKER, Mode.COUPLED,
                    partner={'robot1': 'robot2', 'robot2': 'robot1'}, pair='robot1_robot2')
    board.adopt(['robot1', 'robot2'], DOCKER, Mode.COUPLED,
                partner={'robot1': 'robot2', 'robot2': 'robot1'}, pair='robot1_robot2')
    assert board['robot1'].pair == 'robot1_robot2' and board['robot1'].owner == DOCKER
    with pytest.raises(ModeError, match='robot1 is coupled'):
        board.adopt(['robot1'], FLEET, Mode.MOVING)


def test_release_all_of_an_owner():
    board = ModeBoard(ROBOTS)
    board.claim(['robot1', 'robot2'], DOCKER, Mode.DOCKING, GOAL,
                partner={'robot1': 'robot2', 'robot2': 'robot1'})
    board.claim(['robot3'], FLEET, Mode.MOVING, GOAL)
    assert board.release_all(DOCKER) == ['robot1', 'robot2']
    assert board['robot1'].mode is Mode.IDLE and board['robot3'].mode is Mode.MOVING


# ----- random sequences: never two owners ----------------------------------------------------------
COMMANDERS = [FLEET, DOCKER, '', 'someone']
_ops = st.one_of(
    st.tuples(st.just('claim'),
              st.one_of(st.lists(st.sampled_from(ROBOTS[:2]), min_size=1, max_size=2, unique=True),
                        st.lists(st.sampled_from(ROBOTS + ['robot9']), max_size=3)),
              st.sampled_from(COMMANDERS),
              st.sampled_from([Mode.MOVING, Mode.MOVING, Mode.DOCKING, Mode.COUPLED, Mode.UNDOCKING,
                               Mode.CARRYING, Mode.IDLE]),
              st.sampled_from(['', 'g1', 'g2']), st.booleans()),
    st.tuples(st.just('release'), st.lists(st.sampled_from(ROBOTS[:2]), min_size=1, max_size=2,
                                           unique=True),
              st.sampled_from(COMMANDERS), st.sampled_from(['', 'g1', 'g2'])),
    st.tuples(st.just('alive'), st.sampled_from(ROBOTS), st.sampled_from(['', 'silent'])),
    st.tuples(st.just('release_all'), st.sampled_from(COMMANDERS)),
)


@settings(max_examples=300, deadline=None)
@example([('claim', ['robot1'], FLEET, Mode.MOVING, 'g1', False),
          ('claim', ['robot1'], 'someone', Mode.MOVING, 'g2', False)])
@given(st.lists(_ops, max_size=40))
def test_random_claims_and_releases_never_give_a_robot_two_owners(ops):
    board = ModeBoard(ROBOTS)
    # A reference of who holds what, kept beside the board from the successful operations only.
    held: dict[str, str] = {}
    for op in ops:
        before = {r: board[r] for r in ROBOTS}
        try:
            if op[0] == 'claim':
                _, robots, owner, mode, goal, with_pair = op
                others = {r: 'robot1' if r != 'robot1' else 'robot2' for r in robots}
                board.claim(robots, owner, mode, goal, partner=others if with_pair else None,
                            pair='robot1_robot2' if with_pair else '')
                # It succeeded: every robot was free or already the same owner's.
                for r in robots:
                    assert held.get(r, owner) == owner, (r, held, op)
                    held[r] = owner
            elif op[0] == 'release':
                _, robots, owner, goal = op
                board.release(robots, owner, goal)
                for r in robots:
                    assert held.get(r) == owner, (r, held, op)
                    del held[r]
            elif op[0] == 'alive':
                board.set_responsive(op[1], op[2])
            else:
                for r in board.release_all(op[1]):
                    assert held.pop(r) == op[1]
        except ModeError as exc:
            assert str(exc), op
            assert {r: board[r] for r in ROBOTS} == before, f'refused {op} but changed the board'
        for r in ROBOTS:
            mode = board[r]
            assert mode.owner == held.get(r, ''), (r, mode, held)
            assert (mode.mode in (Mode.IDLE, Mode.UNRESPONSIVE)) == (not mode.owner), mode
            # Exactly this owner may command it (a free robot: anyone).
            for c in COMMANDERS:
                refused = board.refuses(r, c)
                assert (refused is None) == (not mode.owner or c == mode.owner), (r, c, mode)
                if refused:
                    assert refused.startswith(mode.describe())
