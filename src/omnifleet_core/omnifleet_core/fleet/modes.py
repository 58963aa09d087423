"""Robot modes: one commander per robot (pure Python, no ROS).

Each robot of the fleet has exactly one :class:`RobotMode` at a time: what it is doing (a
:class:`Mode`), for whom (its ``owner``: the one commander allowed to drive its wheels), and for which
goal. The fleet planner holds the fleet's :class:`ModeBoard` and publishes it (``/fleet/robot_modes``);
the dock coordinator claims robots from it before it moves them and releases them afterwards; each
navigate server refuses a goal for its robot from anyone but the owner, with the mode's
:meth:`RobotMode.describe` as the reason.

Modes and who may take a robot into them (every other change is refused, with the reason)::

    idle          owner ''        anyone may command it (a user's direct goal is fine)
    unresponsive  owner ''        the fleet hears nothing of it; nobody may claim it
    moving        the fleet       it follows the fleet goal ``goal_id``
    docking       the docker      it docks to ``partner`` (dock goal ``goal_id``)
    coupled       the docker      it is latched in ``pair`` with ``partner``
    carrying      the docker      the pair it is latched in moves for fleet goal ``goal_id``
    undocking     the docker      it separates from ``partner`` after the release

    idle <-> unresponsive                         (the fleet's liveness verdict)
    idle -> moving -> moving (a newer fleet goal of the same owner) -> idle
    idle -> docking -> coupled <-> carrying, coupled -> undocking -> idle; docking -> idle (abort);
    undocking -> coupled (the latch did not open)

A claim names every robot it needs and is taken for all of them or for none. A release (back to
idle) comes from the owner; a claim or release from anyone else is refused and changes nothing.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Iterable


class Mode(str, Enum):
    IDLE = 'idle'
    UNRESPONSIVE = 'unresponsive'
    MOVING = 'moving'
    DOCKING = 'docking'
    COUPLED = 'coupled'
    CARRYING = 'carrying'
    UNDOCKING = 'undocking'


# The commanders that own robots besides a user ('' = a user, i.e. nobody in particular).
FLEET = 'fleet_planner'
DOCKER = 'dock_coordinator'

# The modes a claim may take a robot from (its current mode) into (the key).
_FROM = {
    Mode.MOVING: (Mode.IDLE, Mode.MOVING),
    Mode.DOCKING: (Mode.IDLE,),
    Mode.COUPLED: (Mode.DOCKING, Mode.CARRYING, Mode.UNDOCKING),
    Mode.CARRYING: (Mode.COUPLED, Mode.CARRYING),
    Mode.UNDOCKING: (Mode.COUPLED,),
}
# Modes a robot may leave back to idle (released by its owner).
_RELEASABLE = (Mode.MOVING, Mode.DOCKING, Mode.UNDOCKING)
# Modes whose robot has a partner (and the ones that name a pair too).
_PARTNERED = (Mode.DOCKING, Mode.COUPLED, Mode.CARRYING, Mode.UNDOCKING)
_PAIRED = (Mode.COUPLED, Mode.CARRYING)


def short_id(goal_id: str) -> str:
    """The first 8 hex digits of a goal id, as logs and reasons show it."""
    return goal_id[:8]


@dataclass(frozen=True)
class RobotMode:
    robot: str
    mode: Mode = Mode.IDLE
    owner: str = ''          # the commander that may drive the robot ('' = anyone)
    goal_id: str = ''        # the fleet or dock goal the mode serves (hex), '' = none
    partner: str = ''        # docking, coupled, carrying, undocking: the other robot
    pair: str = ''           # coupled, carrying: the pair's name (its namespace)
    detail: str = ''         # unresponsive: why

    def describe(self) -> str:
        """What the robot is doing, as a sentence to give a refused commander."""
        def goal(kind: str) -> str:
            return f' ({kind} goal {short_id(self.goal_id)})' if self.goal_id else ''
        if self.mode is Mode.IDLE:
            return f'{self.robot} is idle'
        if self.mode is Mode.UNRESPONSIVE:
            return f'{self.robot} is unresponsive' + (f' ({self.detail})' if self.detail else '')
        if self.mode is Mode.MOVING:
            return f'{self.robot} is moving for the fleet' + goal('fleet')
        if self.mode is Mode.DOCKING:
            return f'{self.robot} is docking to {self.partner}' + goal('dock')
        if self.mode is Mode.COUPLED:
            return f'{self.robot} is coupled to {self.partner} in the pair {self.pair}'
        if self.mode is Mode.CARRYING:
            return (f'{self.robot} is carrying with {self.partner} in the pair {self.pair}'
                    + goal('fleet'))
        return f'{self.robot} is undocking from {self.partner}' + goal('dock')

    def refuses(self, commander: str) -> str | None:
        """Why a goal from ``commander`` ('' = a user) is refused for this robot, or None."""
        if not self.owner or commander == self.owner:
            return None
        who = f'the {commander}' if commander else 'a direct goal'
        return (f'{self.describe()}: only the {self.owner} commands it now ({who} is refused; '
                f'cancel the {self.owner}\'s goal first)')


class ModeError(ValueError):
    """A claim or release that the board refused; the message is the reason."""


class ModeBoard:
    """The modes of a fleet's robots: the one place that decides who commands each robot."""

    def __init__(self, robots: Iterable[str]):
        self._modes: dict[str, RobotMode] = {r: RobotMode(r) for r in robots}
        self.version = 0            # bumped at every change (publish when it moved)

    @property
    def robots(self) -> list[str]:
        return list(self._modes)

    def __getitem__(self, robot: str) -> RobotMode:
        return self._modes[robot]

    def get(self, robot: str) -> RobotMode | None:
        return self._modes.get(robot)

    def modes(self) -> list[RobotMode]:
        return list(self._modes.values())

    def refuses(self, robot: str, commander: str) -> str | None:
        """Why ``commander`` may not command ``robot`` now, or None."""
        mode = self._modes.get(robot)
        if mode is None:
            return f'{robot} is not a robot of the fleet ({", ".join(self._modes) or "none"})'
        return mode.refuses(commander)

    # ----- changes -------------------------------------------------------------------------------
    def claim(self, robots: list[str], owner: str, mode: Mode, goal_id: str = '',
              partner: dict[str, str] | None = None, pair: str = '') -> None:
        """Take every robot of ``robots`` into ``mode`` for ``owner`` (all or none); ModeError with
        the reason when one of them cannot be (unknown, another owner's, or no such transition).
        ``partner``: robot -> its partner, for the partnered modes."""
        self._take(robots, owner, Mode(mode), goal_id, partner or {}, pair, None)

    def adopt(self, robots: list[str], owner: str, mode: Mode, goal_id: str = '',
              partner: dict[str, str] | None = None, pair: str = '') -> None:
        """Like :meth:`claim`, but from idle into any claimable mode: a restarted board taking
        over what another source of truth says (e.g. the latched pairs of /fleet/couplings)."""
        self._take(robots, owner, Mode(mode), goal_id, partner or {}, pair,
                   (Mode.IDLE, Mode.UNRESPONSIVE))

    def _take(self, robots, owner, mode, goal_id, partner, pair, allowed_from) -> None:
        if not owner:
            raise ModeError('owner: a claim names its commander')
        if mode not in _FROM:
            raise ModeError(f'mode: {mode.value!r} cannot be claimed (claimable: '
                            f'{", ".join(m.value for m in _FROM)}); release to go idle')
        if not robots:
            raise ModeError('robots: empty; claim at least one robot')
        if len(set(robots)) != len(robots):
            raise ModeError(f'robots: a robot is named twice ({", ".join(robots)})')
        for r in robots:
            current = self._modes.get(r)
            if current is None:
                raise ModeError(self.refuses(r, owner))
            if current.owner and current.owner != owner:
                raise ModeError(current.refuses(owner))
            if current.mode not in (allowed_from or _FROM[mode]):
                raise ModeError(f'{current.describe()}: it cannot become {mode.value} from '
                                f'{current.mode.value}')
            if mode in _PARTNERED and not partner.get(r):
                raise ModeError(f'partner: {mode.value} needs the partner of {r}')
            if mode in _PAIRED and not pair:
                raise ModeError(f'pair: {mode.value} needs the pair\'s name')
        for r in robots:
            self._modes[r] = RobotMode(r, mode, owner, goal_id,
                                       partner.get(r, '') if mode in _PARTNERED else '',
                                       pair if mode in _PAIRED else '')
        self.version += 1

    def release(self, robots: list[str], owner: str, goal_id: str = '') -> None:
        """Give ``robots`` back (idle), all or none: only their owner may, and with ``goal_id`` only
        while they still serve that goal (a newer goal's claim is not released by an older one)."""
        for r in robots:
            current = self._modes.get(r)
            if current is None:
                raise ModeError(self.refuses(r, owner))
            if current.owner != owner:
                raise ModeError(f'{current.describe()}: {owner or "a user"} cannot release it'
                                + (f' (its owner is the {current.owner})' if current.owner else ''))
            if goal_id and current.goal_id != goal_id:
                raise ModeError(f'{current.describe()}: not serving goal {short_id(goal_id)}')
            if current.mode not in _RELEASABLE:
                raise ModeError(f'{current.describe()}: it cannot go idle from '
                                f'{current.mode.value} (undock it first)')
        for r in robots:
            self._modes[r] = RobotMode(r)
        self.version += 1

    def release_all(self, owner: str) -> list[str]:
        """Give back every robot ``owner`` holds in any mode (the owner is gone: nothing drives
        them); returns their names."""
        freed = [r for r, m in self._modes.items() if owner and m.owner == owner]
        for r in freed:
            self._modes[r] = RobotMode(r)
        if freed:
            self.version += 1
        return freed

    def set_responsive(self, robot: str, reason: str) -> None:
        """The fleet's liveness verdict (``reason`` '' = responsive): an idle robot becomes
        unresponsive and back; a robot in an owned mode keeps it (its owner deals with the loss)."""
        current = self._modes[robot]
        if reason and current.mode is Mode.IDLE:
            self._modes[robot] = RobotMode(robot, Mode.UNRESPONSIVE, detail=reason)
        elif not reason and current.mode is Mode.UNRESPONSIVE:
            self._modes[robot] = RobotMode(robot)
        else:
            return
        self.version += 1
