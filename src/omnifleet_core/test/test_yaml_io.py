"""YAML numbers as ROS users write them: ``1e9`` is a number (YAML 1.2), not the string YAML 1.1
makes of it; everything else loads as yaml.safe_load loads it."""
from __future__ import annotations

import math

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from omnifleet_core.fleet import load_fleet_scenario
from omnifleet_core.yaml_io import safe_load


@pytest.mark.parametrize('text, value', [
    ('1e9', 1e9), ('1E9', 1e9), ('-1e-3', -1e-3), ('+5e2', 500.0), ('1.0e+308', 1e308),
    ('1e308', 1e308), ('2.5', 2.5), ('.5', 0.5), ('1.', 1.0), ('-.inf', -math.inf),
])
def test_floats_in_either_notation_are_numbers(text, value):
    assert safe_load(f'{{x: {text}}}') == {'x': value}
    assert isinstance(safe_load(text), float)


def test_yaml_1_1_reads_1e9_as_text_and_we_do_not():
    assert yaml.safe_load('{x: 1e9}') == {'x': '1e9'}           # the behaviour being fixed
    assert safe_load('{x: 1e9}') == {'x': 1e9}
    assert yaml.safe_load('{x: 1e9}') == {'x': '1e9'}           # yaml.SafeLoader itself unchanged


@pytest.mark.parametrize('text, value', [
    ('1', 1), ('-7', -7), ('0', 0), ('true', True), ('null', None), ('robot1', 'robot1'),
    ('e9', 'e9'), ('1e', '1e'), ('1e9x', '1e9x'), ("'1e9'", '1e9'), ('.nan', None),
])
def test_other_scalars_load_as_before(text, value):
    loaded = safe_load(text)
    if value is None and text == '.nan':
        assert math.isnan(loaded)
    else:
        assert loaded == value and type(loaded) is type(value)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(allow_nan=False))
def test_any_float_repr_loads_as_that_float(value):
    assert safe_load(repr(value).replace('inf', '.inf')) == value


def test_scenario_files_take_exponent_numbers(tmp_path):
    (tmp_path / 'tiny.map').write_text('type octile\nheight 1\nwidth 4\nmap\n....\n')
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text('map: tiny.map\ncell_size_m: 5e-1\n'
                        'robots:\n  - {name: robot1, start: {x: 2.5e-1, y: 25e-2, theta: 0}}\n')
    loaded = load_fleet_scenario(scenario)
    assert loaded.cell_size_m == 0.5 and loaded.robots['robot1'].x == 0.25
