"""YAML as ROS users write it: PyYAML's safe loader with the YAML 1.2 rule for numbers.

PyYAML implements YAML 1.1, whose floats need a dot (``1.0e+9``), so ``1e9``, ``1E-3`` and ``5e2``
load as strings there; YAML 1.2 (and what a ``ros2 action send_goal`` user writes) reads them as
numbers. :func:`safe_load` is ``yaml.safe_load`` with the YAML 1.2 core-schema float pattern
(``[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?``, ``.inf``, ``.nan``) added; integers,
booleans and everything else resolve as before. Every YAML file or text a user gives the project
(goals on the command line, scenario files, Nav2 map files, path files, calibration files, noise
profiles) is read with it.
"""
from __future__ import annotations

import re

import yaml

FLOAT_TAG = 'tag:yaml.org,2002:float'
YAML12_FLOAT = re.compile(r'''^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                              |[-+]?\.(?:inf|Inf|INF)
                              |\.(?:nan|NaN|NAN))$''', re.X)


class NumberLoader(yaml.SafeLoader):
    """yaml.SafeLoader that also reads YAML 1.2 floats such as ``1e9`` as numbers."""


# A copy of the safe loader's resolvers (add_implicit_resolver on the subclass copies the dict
# first, so yaml.SafeLoader itself is left as it is); the YAML 1.2 pattern comes after the 1.1 ones,
# so integers stay integers.
NumberLoader.add_implicit_resolver(FLOAT_TAG, YAML12_FLOAT, list('-+0123456789.'))


def safe_load(stream):
    """``yaml.safe_load`` with YAML 1.2 numbers (``1e9`` is the float 1000000000.0)."""
    return yaml.load(stream, Loader=NumberLoader)  # noqa: S506 - a SafeLoader subclass
