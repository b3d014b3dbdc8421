"""Grids and metric factors for the cell scenes."""

from .radial_grid import RadialGrid as RadialGrid, make_radial_grid as make_radial_grid
