"""A cell-centred radial (or planar) finite-volume grid with one ghost cell at each wall.

Conventions
-----------
- ``n`` interior cells between the two walls (the bump-centre planes of P1), plus one ghost
  cell beyond each wall: cell arrays have length ``n + 2``, index 0 and ``n + 1`` are ghosts.
- ``faces`` has length ``n + 1``: face ``j`` separates cells ``j`` and ``j + 1``; face 0 is the
  inner wall and face ``n`` the outer wall.
- Cell centres are face midpoints (so annular cell volumes ``r_c dr`` are exact); each ghost
  mirrors the first interior cell across its wall, so a wall value is the mean of the ghost and
  its neighbour to second order.
- Optional clustering near both walls by the map
  ``r(s) = r_in + W (s - a sin(2 pi s) / (2 pi))``, ``s in [0, 1]``, with ``a = stretch in
  [0, 1)``; ``dr/ds = W (1 - a cos 2 pi s)`` so the wall cells are ``(1 - a)`` times the mean.
  The map is smooth, so the scheme stays second order.

Metric factors (``kind``):

=========  =====================  ====================  ==========================
kind       momentum flux weight   energy flux / volume  strain of u
=========  =====================  ====================  ==========================
annulus    r**2                   r                     r d(u/r)/dr
planar     1                      1                     du/dx
=========  =====================  ====================  ==========================

The azimuthal momentum balance ``r**-2 d(r**2 sigma)/dr + f = 0`` is multiplied by ``r**2`` so
that torque ``2 pi r**2 sigma`` telescopes across faces (P1 Eq. 10 for the axisymmetric cell).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class RadialGrid:
    """Static 1D grid (numpy arrays, not traced). See the module docstring for conventions."""

    kind: str
    faces: np.ndarray  # (n+1,)
    centres: np.ndarray  # (n+2,)
    widths: np.ndarray  # (n+2,)

    @property
    def n(self) -> int:
        return len(self.faces) - 1

    @property
    def r_inner(self) -> float:
        return float(self.faces[0])

    @property
    def r_outer(self) -> float:
        return float(self.faces[-1])

    @property
    def gap(self) -> float:
        return self.r_outer - self.r_inner

    @property
    def centre_spacing(self) -> np.ndarray:
        """Distance between neighbouring centres across each face, ``(n+1,)``."""
        return np.diff(self.centres)

    def momentum_weight(self, r):
        return r**2 if self.kind == "annulus" else np.ones_like(r)

    def energy_weight(self, r):
        return r if self.kind == "annulus" else np.ones_like(r)

    @property
    def volumes(self) -> np.ndarray:
        """Interior cell volumes per unit depth and radian (``r dr``, or ``dx``), ``(n,)``."""
        return self.energy_weight(self.centres[1:-1]) * self.widths[1:-1]


def make_radial_grid(kind: str, r_inner: float, r_outer: float, cells: int, stretch=0.0):
    """Build a :class:`RadialGrid`. For ``kind="planar"`` the coordinate runs over
    ``[r_inner, r_outer]`` as a Cartesian ``x`` (pass ``0, gap``)."""
    if kind not in ("annulus", "planar"):
        raise ValueError(f"geometry kind must be 'annulus' or 'planar', got {kind!r}")
    if not r_outer > r_inner:
        raise ValueError("r_outer must exceed r_inner")
    if kind == "annulus" and r_inner <= 0:
        raise ValueError("an annulus needs r_inner > 0")
    if cells < 2:
        raise ValueError("at least 2 cells are needed")
    if not 0.0 <= stretch < 1.0:
        raise ValueError("stretch must lie in [0, 1)")
    s = np.linspace(0.0, 1.0, cells + 1)
    w = r_outer - r_inner
    faces = r_inner + w * (s - stretch * np.sin(2 * np.pi * s) / (2 * np.pi))
    faces[0], faces[-1] = r_inner, r_outer
    dr = np.diff(faces)
    widths = np.concatenate([dr[:1], dr, dr[-1:]])
    mids = 0.5 * (faces[1:] + faces[:-1])
    centres = np.concatenate([[r_inner - 0.5 * dr[0]], mids, [r_outer + 0.5 * dr[-1]]])
    return RadialGrid(kind=kind, faces=faces, centres=centres, widths=widths)
