"""The 2D (r, z) Couette cell: differentiable parameters, static structure and storage layout.

The 2D cell of P1 is the annulus between the bump-centre planes times ``z in [0, H]`` between
two flat frictional side walls (PHYSICS.md §5.2, §6.2). It reuses the 1D model
(:class:`~gasgrain.scenes.couette_model.CouetteModel`: radial grid, closures, effects, bump
geometry) and adds the depth, the number of cells across it and the side-wall model.

Storage layout (one radial column = one "cell" of the structured solver)
-------------------------------------------------------------------------
``Y`` has shape ``(nr + 2, M)`` with ``M = m (nz + 2) + 1``: for radial cell ``i`` (ghosts
``0`` and ``nr + 1`` beyond the bumpy walls) the ``m`` fields (``u_s, log_T, x_nu[, u_g]``)
on ``nz`` interior cells plus one ghost cell beyond each side wall (index ``0`` at ``z = 0``,
``nz + 1`` beyond ``z = H``), field-major (``Y[i, a * (nz + 2) + j]``), then ``ln p`` of the
column (``p`` depends on ``r`` only, ∂p/∂z = 0 in microgravity). The global unknown is
``Lambda = ln p`` of the inner ghost column, fixed by the mean solid fraction over the volume.
With this layout a residual row of column ``i`` depends on columns ``i - 1, i, i + 1`` only, so
the exact bordered block-tridiagonal Newton of :mod:`gasgrain.solver` applies unchanged, with
dense ``M x M`` blocks.

Dimensionless units as in 1D (PHYSICS.md §1): lengths by d, speeds by dU, T by dU**2,
stresses by rho_s dU**2; St = tau_s dU / W with W the gap between the bump-centre planes.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .couette_model import CouetteModel, CouetteParams, model_from_scene, params_from_scene


__all__ = ["Couette2DParams", "Couette2DModel", "params2d_from_scene", "model2d_from_scene"]


class Couette2DParams(eqx.Module):
    """Differentiable parameters of the 2D cell: the 1D ones plus the side walls.

    Attributes
    ----------
    base : CouetteParams
        Grain, bump, gas and operating-point parameters (as in 1D).
    e_sw, mu_sw, beta0_sw : scalar arrays
        Side-wall normal restitution, Coulomb friction and tangential restitution
        (PHYSICS.md §6.2), ``side_walls.e``, ``.mu``, ``.beta0``.
    side_speed : scalar array
        Azimuthal speed of both side walls, in the units of the boundary speeds
        (``side_walls.speed``; divided by dU = |inner - outer| in the residual).
    """

    base: CouetteParams
    e_sw: jnp.ndarray
    mu_sw: jnp.ndarray
    beta0_sw: jnp.ndarray
    side_speed: jnp.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class Couette2DModel:
    """Static structure of a 2D Couette-cell problem (hashable by :attr:`key`).

    Attributes
    ----------
    base : CouetteModel
        Radial grid, closures, effects, bump geometry, tolerances (the 1D model).
    nz : int
        Interior cells across the depth (uniform spacing ``depth / nz``).
    depth : float
        Distance H between the flat side walls, in d.
    side_model : {"quadrature", "sliding"}
        Flat-wall model of :func:`gasgrain.walls.flat_wall_ratios` (PHYSICS.md §6.2).
    """

    base: CouetteModel
    nz: int
    depth: float
    side_model: str = "quadrature"

    @property
    def key(self) -> tuple:
        return ("2d", self.base.key, self.nz, self.depth, self.side_model)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, Couette2DModel) and self.key == other.key

    # --- layout -----------------------------------------------------------------------
    @property
    def nr(self) -> int:
        return self.base.grid.n

    @property
    def n_fields(self) -> int:
        return self.base.n_fields

    @property
    def fields(self) -> tuple[str, ...]:
        return self.base.fields

    @property
    def equations(self) -> tuple[str, ...]:
        eqs = list(self.base.equations)
        eqs[2] = "equation of state"
        return tuple(eqs)

    @property
    def block_size(self) -> int:
        """``M = m (nz + 2) + 1`` unknowns per radial column."""
        return self.n_fields * (self.nz + 2) + 1

    @property
    def dz(self) -> float:
        return self.depth / self.nz

    @property
    def z_centres(self) -> np.ndarray:
        """Cell centres in z including the two ghosts (mirrors of the wall cells), ``(nz+2,)``."""
        return (np.arange(self.nz + 2) - 0.5) * self.dz

    @property
    def z_faces(self) -> np.ndarray:
        """Face positions in z, ``(nz+1,)``; face 0 is the wall at z = 0."""
        return np.arange(self.nz + 1) * self.dz

    def jacobian_pattern(self):
        """Sparsity of a radial column's Jacobian blocks (:class:`gasgrain.solver.BlockPattern`).

        Every row of cell ``(i, j)`` depends on cells ``j - 1, j, j + 1`` of the neighbouring
        columns and on ``ln p_i`` (5-point stencil, wall rows averaging two cells in z): colour
        ``3 a + j mod 3`` for field ``a`` at z cell ``j`` and one colour for ``ln p``, so
        ``C = 3 m + 1`` colours whatever ``nz``. The radial-balance row (a depth average) is
        the one dense row. Checked against ``jax.jacfwd`` in the tests.
        """
        from ..solver import BlockPattern

        m, nz2 = self.n_fields, self.nz + 2
        M, C = self.block_size, 3 * m + 1
        a = np.repeat(np.arange(m), nz2)
        j = np.tile(np.arange(nz2), m)
        colours = np.concatenate([3 * a + j % 3, [C - 1]])
        cand = -np.ones((M, C), int)
        for row in range(M - 1):
            jr = j[row]
            for jj in (jr - 1, jr, jr + 1):
                if 0 <= jj < nz2:
                    for b in range(m):
                        cand[row, 3 * b + jj % 3] = b * nz2 + jj
            cand[row, C - 1] = M - 1
        return BlockPattern(colours=colours, candidates=cand, dense_rows=np.array([M - 1]))

    def unpack(self, Y):
        """``Y (nr+2, M) -> (fields (m, nr+2, nz+2), lnp (nr+2,))``."""
        m, nz2 = self.n_fields, self.nz + 2
        F = Y[:, : m * nz2].reshape(Y.shape[0], m, nz2)
        return jnp.moveaxis(F, 1, 0), Y[:, -1]

    def pack(self, fields, lnp):
        """Inverse of :meth:`unpack`; ``fields`` is ``(m, nr+2, nz+2)``."""
        n = fields.shape[1]
        F = jnp.moveaxis(fields, 0, 1).reshape(n, -1)
        return jnp.concatenate([F, lnp[:, None]], axis=1)


def params2d_from_scene(scene) -> Couette2DParams:
    """The differentiable parameters of a 2D :class:`gasgrain.scenes.spec.Scene`."""
    f = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    sw = scene.side_walls
    return Couette2DParams(
        base=params_from_scene(scene), e_sw=f(sw.e), mu_sw=f(sw.mu), beta0_sw=f(sw.beta0),
        side_speed=f(sw.speed),
    )


def model2d_from_scene(scene) -> Couette2DModel:
    """The static :class:`Couette2DModel` of a scene (uses ``geometry.cells_z`` and ``depth``)."""
    return Couette2DModel(
        base=model_from_scene(scene), nz=int(scene.geometry.cells_z),
        depth=float(scene.geometry.depth), side_model=str(scene.side_walls.model),
    )
