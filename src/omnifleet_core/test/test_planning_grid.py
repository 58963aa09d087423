"""Map loaders (MovingAI, Nav2 yaml+pgm), the world transform and footprint inflation."""
import math
from pathlib import Path

import numpy as np
import pytest

from omnifleet_core.planning import (Grid, MapFormatError, load_map, load_nav2_map, load_scenario,
                                     parse_movingai_map, save_nav2_map)
from omnifleet_core.planning.grid import format_movingai_map

DATA = Path(__file__).resolve().parents[3] / '..' / 'shared' / 'data' / 'mapf'

SMALL = """type octile
height 3
width 4
map
.@..
..T.
@...
"""


def test_movingai_parse_rows_in_file_order():
    g = parse_movingai_map(SMALL)
    assert (g.width, g.height) == (4, 3)
    assert g.blocked[0, 1] and g.blocked[1, 2] and g.blocked[2, 0]
    assert g.blocked.sum() == 3
    assert not g.is_free((1, 0)) and g.is_free((0, 0)) and not g.is_free((4, 0))
    assert g.neighbours((0, 1)) == [(1, 1), (0, 0)]


def test_movingai_round_trip_and_errors():
    g = parse_movingai_map(SMALL)
    again = parse_movingai_map(format_movingai_map(g))
    np.testing.assert_array_equal(g.blocked, again.blocked)
    with pytest.raises(MapFormatError, match='unknown terrain'):
        parse_movingai_map(SMALL.replace('T', 'x'))
    with pytest.raises(MapFormatError, match='expected 3 map rows'):
        parse_movingai_map('\n'.join(SMALL.splitlines()[:-1]))


@pytest.mark.skipif(not DATA.is_dir(), reason='benchmark data not present')
def test_benchmark_map_free_cells_match_readme():
    assert load_map(DATA / 'warehouse-10-20-10-2-1.map').free_cell_count == 5699
    assert load_map(DATA / 'random-32-32-10.map').free_cell_count == 922
    agents = load_scenario(DATA / 'random-32-32-10-random-1.scen', 5)
    assert len(agents) == 5 and agents[0].map_width == 32


def test_nav2_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    g = Grid(rng.random((7, 11)) < 0.3, cell_size_m=0.05, name='r')
    save_nav2_map(g, tmp_path / 'm.yaml')
    back = load_nav2_map(tmp_path / 'm.yaml')
    np.testing.assert_array_equal(back.blocked, g.blocked)
    assert back.cell_size_m == pytest.approx(0.05)
    assert back.source_origin_m == (0.0, 0.0, 0.0)
    assert load_map(tmp_path / 'm.yaml').blocked.shape == (7, 11)


def test_nav2_ascii_pgm_thresholds_and_unknown(tmp_path):
    # one row: white (free), black (occupied), mid grey (unknown -> blocked), light grey (free)
    (tmp_path / 'a.pgm').write_text('P2\n# test\n4 1\n255\n255 0 128 230\n')
    (tmp_path / 'a.yaml').write_text('image: a.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n'
                                     'negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n')
    g = load_nav2_map(tmp_path / 'a.yaml')
    assert g.blocked.tolist() == [[False, True, True, False]]
    assert g.source_origin_m == (1.0, 2.0, 0.0)
    (tmp_path / 'b.yaml').write_text('resolution: 0.1\n')
    with pytest.raises(MapFormatError, match="missing field 'image'"):
        load_nav2_map(tmp_path / 'b.yaml')


def test_world_transform():
    g = Grid(np.zeros((4, 6), dtype=bool))
    assert g.cell_size_m == 0.5
    assert g.cell_to_world((0, 0)) == pytest.approx((0.25, 0.25))
    assert g.cell_to_world((5, 3)) == pytest.approx((2.75, 1.75))
    for cell in [(0, 0), (5, 3), (2, 1)]:
        assert g.world_to_cell(*g.cell_to_world(cell)) == cell
    assert g.world_to_cell(0.49, 0.51) == (0, 1)
    with pytest.raises(ValueError, match='outside the map'):
        g.world_to_cell(3.01, 0.1)
    with pytest.raises(ValueError, match='outside the map'):
        g.world_to_cell(-0.01, 0.1)


def test_occupancy_round_trip():
    g = parse_movingai_map(SMALL)
    data = g.to_occupancy_data()
    back = Grid.from_occupancy(g.width, g.height, data, 0.5)
    np.testing.assert_array_equal(back.blocked, g.blocked)
    unknown = Grid.from_occupancy(2, 1, [-1, 0], 0.5)
    assert unknown.blocked.tolist() == [[True, False]]


def test_inflation_disc_fits():
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[4, 4] = True
    g = Grid(blocked, cell_size_m=1.0)
    same = g.inflated(0.5)       # a disc of radius s/2 fits in its own cell
    assert same.blocked.sum() == 1   # touching the neighbours or the map border is allowed
    ring = g.inflated(0.6)       # reaches the 4 edge neighbours (gap 0.5) but not the diagonals (0.707)
    assert ring.blocked[0].all() and ring.blocked[:, -1].all() and not ring.blocked[1, 1]  # map border
    assert ring.blocked[4, 3] and ring.blocked[3, 4] and not ring.blocked[3, 3]
    big = g.inflated(0.5, clearance_m=0.3)  # 0.8 m > 0.707 m: diagonals blocked too, distance-2 cells not
    assert big.blocked[3, 3] and not big.blocked[4, 2]
    for cell_row, cell_col in zip(*np.nonzero(~big.blocked)):
        cx, cy = cell_col + 0.5, cell_row + 0.5
        # nearest point of the obstacle square [4, 5] x [4, 5]
        dx = max(4 - cx, 0, cx - 5)
        dy = max(4 - cy, 0, cy - 5)
        assert math.hypot(dx, dy) >= 0.8 - 1e-9
