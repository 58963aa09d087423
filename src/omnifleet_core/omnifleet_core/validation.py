"""Bounded values: the checks every input from outside (action goals, node parameters, scenario
files, dashboard requests) passes before any arithmetic is done on it.

Each ``check_*`` function returns ``None`` when the value is inside the range where the code that
uses it is correct, else the reason as one line naming the field, the value and the range, e.g.
``waypoints[0].x: 1e+308 m is outside the workspace (-1000..1000 m)``. ``require_*`` raise
ValueError with that reason instead (for parameters and files, which fail at start-up). Reasons
never echo more than a short excerpt of the input, so an odd string cannot blow up a log line or
a GoalRejection message.

Bounds of the robot's world (SI units, map frame):

* ``WORKSPACE_M``: a robot without a map takes points with |x|, |y| <= 1000 m; with a map, the map's
  extent is the bound (:mod:`omnifleet_core.fleet.requests`).
* ``MAX_HEADING_RAD``: headings within two turns either way (4 pi), enough for any convention
  ((-pi, pi], [0, 2 pi)) while keeping the trigonometry meaningful.
* ``MAX_TIME_S``: times relative to a goal's start (earliest arrivals, planning limits) within an
  hour.
* ``MAX_NAME_LENGTH``: robot and pair names are ROS name components (letters, digits, _, starting
  with a letter) of at most 64 characters.
"""
from __future__ import annotations

import math
import re
from typing import Iterable, Sized

WORKSPACE_M = 1000.0
MAX_HEADING_RAD = 4.0 * math.pi
MAX_TIME_S = 3600.0
MAX_NAME_LENGTH = 64
MAX_TEXT_LENGTH = 64
_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')
_TEXT = re.compile(r'[A-Za-z0-9_.\-]*')
_EXCERPT = 40


def shown(value) -> str:
    """A short printable form of ``value`` for a reason: numbers with %g, other things as their repr
    cut to 40 characters."""
    if isinstance(value, float):
        return f'{value:g}'
    text = repr(value)
    return text if len(text) <= _EXCERPT else f'{text[:_EXCERPT - 3]}...'


def _span(low: float, high: float, unit: str) -> str:
    unit = f' {unit}' if unit else ''
    return f'{low:g}..{high:g}{unit}'


def is_number(value) -> bool:
    """A real number (int or float, not bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_number(value, field: str, low: float, high: float, unit: str = '', where: str = '',
                 low_open: bool = False) -> str | None:
    """``value`` must be a finite number with ``low <= value <= high`` (``low < value`` when
    ``low_open``); ``where`` names the range (e.g. 'the workspace')."""
    if not is_number(value):
        return f'{field}: expected a number, got {shown(value)}'
    try:
        v = float(value)
    except OverflowError:           # an int beyond any float
        return f'{field}: {shown(value)} is outside {where or "the range"} ({_span(low, high, unit)})'
    if not math.isfinite(v):
        return f'{field}: not a finite number ({v})'
    if v < low or v > high or (low_open and v <= low):
        u = f' {unit}' if unit else ''
        bracket = f'(> {low:g} and <= {high:g}{u})' if low_open else f'({_span(low, high, unit)})'
        return f'{field}: {v:g}{u} is outside {where or "the range"} {bracket}'
    return None


def check_count(items: Sized, field: str, low: int, high: int, what: str = 'items') -> str | None:
    """The number of ``items`` must be within ``low..high``."""
    n = len(items)
    if n < low:
        return f'{field}: {n} {what}; give at least {low}' if n else f'{field}: empty; give at least {low}'
    if n > high:
        return f'{field}: {n} {what} is more than the limit of {high}'
    return None


def check_name(value, field: str, max_length: int = MAX_NAME_LENGTH) -> str | None:
    """A ROS name component: letters, digits and _, starting with a letter, at most ``max_length``."""
    if not isinstance(value, str):
        return f'{field}: expected a name, got {shown(value)}'
    if not value:
        return f'{field}: empty; name a robot'
    if len(value) > max_length:
        return f'{field}: {len(value)} characters is longer than the limit of {max_length}'
    if not _NAME.fullmatch(value):
        return (f'{field}: {shown(value)} is not a name (use letters, digits and _ only, starting '
                f'with a letter)')
    return None


def check_choice(value, field: str, known: Iterable[str], allow_empty: bool = True) -> str | None:
    """One of ``known`` (or empty when ``allow_empty``)."""
    known = list(known)
    if not isinstance(value, str):
        return f'{field}: expected a string, got {shown(value)}'
    if (value == '' and allow_empty) or value in known:
        return None
    return f'{field}: unknown {shown(value)}; known: {", ".join(known)}'


def check_text(value, field: str, max_length: int = MAX_TEXT_LENGTH) -> str | None:
    """A short token (letters, digits, ``_ . -``) of at most ``max_length`` characters."""
    if not isinstance(value, str):
        return f'{field}: expected a string, got {shown(value)}'
    if len(value) > max_length:
        return f'{field}: {len(value)} characters is longer than the limit of {max_length}'
    if not _TEXT.fullmatch(value):
        return f'{field}: {shown(value)} has characters other than letters, digits, _ . -'
    return None


def first(*reasons: str | None) -> str | None:
    """The first reason that is not None (checks evaluated by the caller, in order)."""
    for reason in reasons:
        if reason is not None:
            return reason
    return None


def check_pose(x, y, theta, field: str, low_xy: tuple[float, float] = (-WORKSPACE_M, -WORKSPACE_M),
               high_xy: tuple[float, float] = (WORKSPACE_M, WORKSPACE_M),
               where: str = 'the workspace') -> str | None:
    """A pose (x [m], y [m], theta [rad]): x, y inside the box, theta within +-MAX_HEADING_RAD."""
    for name, value, low, high in (('x', x, low_xy[0], high_xy[0]), ('y', y, low_xy[1], high_xy[1])):
        reason = check_number(value, f'{field}.{name}', low, high, 'm', where)
        if reason:
            return reason
    return check_number(theta, f'{field}.theta', -MAX_HEADING_RAD, MAX_HEADING_RAD, 'rad',
                        'two turns either way')


# ----- parameters and files: raise at start-up ---------------------------------------------------
def require_number(value, field: str, low: float, high: float, unit: str = '',
                   low_open: bool = False) -> float:
    """``value`` as a float if :func:`check_number` passes, else ValueError with the reason."""
    reason = check_number(value, field, low, high, unit, low_open=low_open)
    if reason:
        raise ValueError(reason)
    return float(value)


def require_parameters(values: dict, ranges: dict) -> None:
    """Check node parameters: ``ranges`` maps a name to (low, high, unit[, low_open]); ValueError
    with the first parameter out of its range (named as the user sets it: ``-p name:=...``)."""
    for name, spec in ranges.items():
        if name in values:
            low, high, unit, *rest = spec
            require_number(values[name], name, low, high, unit, bool(rest and rest[0]))


# ----- the robot-level goal: /<robot>/navigate_waypoints -----------------------------------------
def check_navigate_goal(waypoints, max_speed_mps, position_tolerance_m, heading_tolerance_rad,
                        controller, earliest_arrival_s, max_linear_speed_m_s: float,
                        controllers: Iterable[str], max_waypoints: int,
                        workspace_m: float = WORKSPACE_M) -> str | None:
    """Why a NavigateWaypoints goal cannot be followed, naming the field, or None.

    ``waypoints``: (x [m], y [m], theta [rad]) in the map frame, each inside +-``workspace_m``;
    ``max_speed_mps`` in (0, what the wheels allow in every direction]; tolerances in (0, 1] m and
    (0, pi] rad; ``earliest_arrival_s`` none or one per waypoint in 0..MAX_TIME_S.
    """
    if not waypoints:
        return 'waypoints: empty; give at least one waypoint'
    if len(waypoints) > max_waypoints:
        return (f'waypoints: {len(waypoints)} waypoints is more than the limit of {max_waypoints}; '
                f'split the path into several goals')
    box = (-workspace_m, -workspace_m), (workspace_m, workspace_m)
    for i, (x, y, theta) in enumerate(waypoints):
        reason = check_pose(x, y, theta, f'waypoints[{i}]', *box)
        if reason:
            return reason
    if is_number(max_speed_mps) and math.isfinite(max_speed_mps) and max_speed_mps > max_linear_speed_m_s:
        return (f'max_speed_mps: {max_speed_mps:.3f} m/s is above what the wheels allow in every '
                f'direction ({max_linear_speed_m_s:.3f} m/s)')
    reason = first(
        check_number(max_speed_mps, 'max_speed_mps', 0.0, max_linear_speed_m_s, 'm/s',
                     'what the wheels allow', low_open=True),
        check_number(position_tolerance_m, 'position_tolerance_m', 0.0, 1.0, 'm', low_open=True),
        check_number(heading_tolerance_rad, 'heading_tolerance_rad', 0.0, math.pi, 'rad',
                     low_open=True),
        check_choice(controller, 'controller', controllers))
    if reason:
        return reason
    times = list(earliest_arrival_s)
    if times:
        if len(times) != len(waypoints):
            return (f'earliest_arrival_s: need one per waypoint ({len(waypoints)}) or none, got '
                    f'{len(times)}')
        for i, t in enumerate(times):
            reason = check_number(t, f'earliest_arrival_s[{i}]', 0.0, MAX_TIME_S, 's')
            if reason:
                return reason
    return None


def guarded(check, *args) -> str | None:
    """``check(*args)`` (a reason or None), with any exception it raises turned into a rejection
    reason: a goal callback must answer every goal, and an exception escaping it kills the node
    (under rclpy's EventsExecutor, with SIGSEGV). The checks above are written not to raise; this
    is the last line, for a bug in them."""
    try:
        return check(*args)
    except Exception as exc:  # noqa: BLE001 - any failure of a check is a rejection
        return f'the goal could not be checked ({type(exc).__name__}: {shown(str(exc))}); rejected'
