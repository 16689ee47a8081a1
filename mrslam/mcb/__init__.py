"""Minimum cycle bases of map graphs, batch and incremental (pure graph algorithms).

- :class:`CycleBasis` keeps the minimum cycle basis of a forest of map graphs
  current through node additions, loop closures and map/graph fusions
  (sections III and IV of the paper), locally.
- :func:`depina` computes a minimum cycle basis of a networkx graph from scratch.
- :class:`Cycle` is the frozen value both return.

This package depends on networkx and numpy only; the manager and the viewer
build on it, never the reverse.
"""

from .basis import CycleBasis
from .cycle import Cycle
from .depina import depina

__all__ = ["CycleBasis", "Cycle", "depina"]
