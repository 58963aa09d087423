"""omnifleet's compiled planning core (C++17, pybind11; the extension module ``_core``).

Called only through ``omnifleet_core.planning.native``, which checks ``SOURCE_HASH`` against the
sources in ../src (see there).
"""
from ._core import SOURCE_HASH, Lifelong, bfs_tables, lacam

__all__ = ['SOURCE_HASH', 'Lifelong', 'bfs_tables', 'lacam']
