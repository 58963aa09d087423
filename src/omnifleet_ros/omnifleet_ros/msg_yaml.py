"""Filling ROS messages from YAML-style data and back, field by field (what ``ros2 action send_goal``
does with ``rosidl_runtime_py``, which is not installable here).

Unknown fields and wrong types are errors naming the field path; numbers are never silently truncated
(a float for an integer field is an error), bools are not numbers. The YAML text is read with
:func:`load_yaml`: numbers as YAML 1.2 and ROS users write them (``1e9`` is a number).
"""
from __future__ import annotations

import hashlib
import importlib
import json
import math
import re

from omnifleet_core.yaml_io import safe_load

_INT_TYPES = {'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'byte', 'char',
              'octet'}
_FLOAT_TYPES = {'float', 'double', 'float32', 'float64'}
_INT_RANGES = {'int8': (-2**7, 2**7 - 1), 'uint8': (0, 2**8 - 1), 'int16': (-2**15, 2**15 - 1),
               'uint16': (0, 2**16 - 1), 'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1),
               'int64': (-2**63, 2**63 - 1), 'uint64': (0, 2**64 - 1), 'byte': (0, 255),
               'char': (0, 255), 'octet': (0, 255)}


class FieldError(ValueError):
    """A message field could not be filled: says which and why."""


def load_yaml(text: str):
    """The data of a YAML (flow) text such as a goal, with ``1e9`` a number (YAML 1.2), not the
    string YAML 1.1 makes of it; yaml.YAMLError if it is not YAML."""
    return safe_load(text)


def import_interface(type_name: str):
    """The class for 'pkg/action/Name', 'pkg/msg/Name' or 'pkg/srv/Name'."""
    match = re.fullmatch(r'([A-Za-z_][\w]*)/(action|msg|srv)/([A-Z]\w*)', type_name)
    if not match:
        raise ValueError(f'interface type {type_name!r}: expected PACKAGE/action|msg|srv/Name, '
                         f'e.g. omnifleet_interfaces/action/NavigateWaypoints')
    package, kind, name = match.groups()
    try:
        module = importlib.import_module(f'{package}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'interface type {type_name!r} not found: {exc}') from None


def _sequence_inner(type_str: str) -> str | None:
    match = re.fullmatch(r'sequence<(.+?)(?:, ?\d+)?>', type_str)
    if match:
        return match.group(1)
    match = re.fullmatch(r'(.+)\[\d*\]', type_str)
    return match.group(1) if match else None


def _message_class(type_str: str):
    package, name = type_str.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _convert(value, type_str: str, path: str):
    inner = _sequence_inner(type_str)
    if inner is not None:
        if not isinstance(value, list):
            raise FieldError(f'{path}: expected a list, got {type(value).__name__} {value!r}')
        return [_convert(v, inner, f'{path}[{i}]') for i, v in enumerate(value)]
    base = re.sub(r'<=?\d+$', '', type_str)
    if '/' in base:
        if not isinstance(value, dict):
            raise FieldError(f'{path}: expected a mapping for {base}, got {value!r}')
        msg = _message_class(base)()
        fill_message(msg, value, path)
        return msg
    if base == 'boolean':
        if not isinstance(value, bool):
            raise FieldError(f'{path}: expected true or false, got {value!r}')
        return value
    if base in _FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FieldError(f'{path}: expected a number, got {value!r}')
        return float(value)
    if base in _INT_TYPES:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FieldError(f'{path}: expected an integer, got {value!r}'
                             + (' (no silent truncation of a fraction)' if isinstance(value, float)
                                else ''))
        low, high = _INT_RANGES[base]
        if not low <= value <= high:
            raise FieldError(f'{path}: {value} is outside the range of {base} [{low}, {high}]')
        return value
    if base in ('string', 'wstring'):
        if not isinstance(value, str):
            raise FieldError(f'{path}: expected a string, got {value!r}')
        return value
    raise FieldError(f'{path}: unsupported field type {type_str}')


def fill_message(msg, data: dict | None, path: str = ''):
    """Set the fields of ``msg`` from a mapping; returns ``msg``."""
    if data is None:
        return msg
    if not isinstance(data, dict):
        raise FieldError(f'{path or "goal"}: expected a mapping of field names, got {data!r}')
    fields = msg.get_fields_and_field_types()
    for key, value in data.items():
        where = f'{path}.{key}' if path else str(key)
        if key not in fields:
            raise FieldError(f'{where}: unknown field; {type(msg).__name__} has '
                             f'{", ".join(fields) or "no fields"}')
        try:
            setattr(msg, key, _convert(value, fields[key], where))
        except (AssertionError, TypeError, ValueError) as exc:
            if isinstance(exc, FieldError):
                raise
            raise FieldError(f'{where}: {exc}') from None
    return msg


def message_to_data(msg):
    """A message as plain dicts/lists/numbers, for YAML output."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {name: message_to_data(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == 'array' or hasattr(msg, 'tolist'):
        return [message_to_data(v) for v in (msg.tolist() if hasattr(msg, 'tolist') else msg)]
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)
    return msg


def goal_fingerprint(msg) -> str:
    """Hex SHA-256 of the message's fields as canonical JSON (sorted keys, floats as repr).

    Action servers put it in a GoalRejection so that a client can tell which goal was rejected.
    (Not the CDR bytes: their alignment padding is not guaranteed to be deterministic.)
    """
    text = json.dumps(message_to_data(msg), sort_keys=True, separators=(',', ':'), default=str)
    return hashlib.sha256(text.encode()).hexdigest()
