r"""The Couette-cell model: one parameter pytree and one static structure, 1D or 2D.

:class:`CouetteParams` holds every number gradients may flow to (grains, bumps, gas, operating
point and the flat side walls), flat, named as in the parameter table of
:mod:`.parameters`. :class:`CouetteModel` holds what is static: the radial grid, an optional
depth grid (``nz`` cells across the depth ``H``; ``nz = 0`` is the 1D radial profile of an
infinitely deep cell), the closure choices, the effects that are on (the scene's
:class:`gasgrain.scenes.spec.Effects`) and the layout of the unknowns. Building a residual
from a model traces only the terms of the effects that are on, and the side-wall parameters
enter only the 2D residual.

Dimensionless units (P1 = Louge et al., the microgravity Couette cell): lengths by d,
velocities by the relative boundary speed dU, granular temperature by dU**2, stresses by
rho_s dU**2. With W the distance between the bump-centre planes and St = tau_s dU / W (the
cell Stokes number), the dimensionless relaxation time is tau_s* = St W, the gas viscosity
mu_g* = 1/(18 tau_s*) (tau_s = rho_s d**2 / (18 mu_g)), and the drag coefficient
beta* = nu (1 - nu)**2 R_drag / tau_s* (Koch & Sangani 1999).

Storage layout of the 1D cell: ``Y (n + 2, m)``, one row per radial cell (a ghost beyond
each bumpy wall), fields ``u_s, log_T, x_nu[, u_g]``; the global unknown ``Lambda = ln p`` of
the inner ghost. 2D cell: ``Y (nr + 2, M)`` with ``M = m (nz + 2) + 1``: for radial cell ``i``
the ``m`` fields on ``nz`` interior cells plus a ghost beyond each side wall, field-major
(``Y[i, a (nz + 2) + j]``), then ``ln p_i`` of the column (``p`` depends on ``r`` only,
dp/dz = 0 in microgravity). A residual row of column ``i`` depends on columns ``i - 1, i,
i + 1`` only, so the bordered block-tridiagonal Newton of :mod:`gasgrain.solver` applies in
both dimensions (dense ``M x M`` blocks in 2D).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ...closures import KineticTheory
from ...geometry import RadialGrid
from ..spec import Effects


__all__ = ["CouetteParams", "CouetteModel", "Effects"]


class CouetteParams(eqx.Module):
    """Differentiable parameters of the Couette cell (dimensionless scalars; ``k1`` is (4,)).

    One flat pytree for the 1D and the 2D cell; the side-wall fields (``e_sw``, ``mu_sw``,
    ``beta0_sw``, ``side_speed``) enter the 2D residual only. Names, scene keys, units and
    domains: :data:`gasgrain.scenes.couette.parameters.PARAMETERS`.
    """

    e: jnp.ndarray  # sphere-sphere normal restitution
    mu_f: jnp.ndarray  # sphere-sphere Coulomb friction (enters through e_eff)
    e_w: jnp.ndarray  # sphere-bump normal restitution
    mu_w: jnp.ndarray  # sphere-bump friction
    beta0_w: jnp.ndarray  # sphere-bump tangential restitution
    nu_mean: jnp.ndarray  # mean solid fraction over the cell
    stokes: jnp.ndarray  # St = tau_s dU / W (1e300 when the scene is dry)
    inner_speed: jnp.ndarray
    outer_speed: jnp.ndarray
    rdiss_scale: jnp.ndarray  # multiplier on Sangani's R_diss
    k1: jnp.ndarray  # (4,) coefficients of k1(nu)
    log_eps_m: jnp.ndarray  # ln of the lubrication cut-off
    beta0: jnp.ndarray  # sphere-sphere tangential restitution (kept for future closures)
    e_sw: jnp.ndarray  # sphere-side-wall normal restitution (2D)
    mu_sw: jnp.ndarray  # sphere-side-wall Coulomb friction (2D)
    beta0_sw: jnp.ndarray  # sphere-side-wall tangential restitution (2D)
    side_speed: jnp.ndarray  # side-wall speed, in the units of the boundary speeds (2D)


@dataclasses.dataclass(frozen=True, eq=False)
class CouetteModel:
    """Static structure of a Couette-cell problem (not traced), 1D (``nz = 0``) or 2D.

    Two models with the same :attr:`key` compile to the same program (compiled solvers are
    cached on it), so sweeping parameters never recompiles.

    Attributes
    ----------
    grid : RadialGrid
        Finite volumes across the gap between the bump-centre planes.
    kt : KineticTheory
        Closure choices (g0, transport, dissipation, friction model).
    effects : Effects
        Terms the residual holds (the dry rule already applied).
    theta_b : float
        Bump contact half-angle (Richman 1988; P1 Eqs. 15-16).
    nz, depth, side_model :
        Cells across the depth (0: the 1D cell), distance H between the flat side walls (in
        d), and the flat-wall model of :func:`gasgrain.walls.flat_wall_ratios`.
    bump_contact_model, side_contact_model :
        Tangential contact velocity of the frictional impacts at the bumps and at the side
        walls (``"spin_fluctuation"``: with the slaved spin fluctuation, Θ/T =
        :func:`gasgrain.closures.friction.rotational_temperature_ratio` of the grains' e,
        μ_f; ``"translational_only"``: spin neglected; docs/physics.md §6.5).
    """

    grid: RadialGrid
    kt: KineticTheory
    effects: Effects
    theta_b: float
    gas_viscosity_model: str = "pure"  # or "volume_fraction": (1 - nu) mu_g
    tol: float = 1e-10
    max_steps: int = 60
    dtype: str = "float64"
    nz: int = 0
    depth: float = 0.0
    side_model: str = "quadrature"
    bump_contact_model: str = "spin_fluctuation"
    side_contact_model: str = "spin_fluctuation"

    @property
    def structure_key(self) -> tuple:
        """What a compiled program of this model depends on: grids, closures, effects, wall
        models, Newton step limit and dtype -- not the tolerance, which the scene driver's
        compiled solver takes as a run-time argument (:mod:`.solve`)."""
        g = self.grid
        k = (g.kind, tuple(g.faces.tolist()), self.kt, self.effects, self.theta_b,
             self.gas_viscosity_model, self.max_steps, self.dtype, self.bump_contact_model)
        return k + (("2d", self.nz, self.depth, self.side_model, self.side_contact_model)
                    if self.nz else ())

    @property
    def key(self) -> tuple:
        """:attr:`structure_key` and the tolerance: equal keys, equal models (programs that
        bake ``tol`` in, e.g. the jitted steady states of ``inference``, are cached on it)."""
        return self.structure_key + (self.tol,)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, CouetteModel) and self.key == other.key

    # --- dimension ----------------------------------------------------------------------
    @property
    def dimensions(self) -> int:
        return 2 if self.nz else 1

    def radial(self) -> "CouetteModel":
        """The 1D cell of the same radial grid, closures and effects (no side walls)."""
        return dataclasses.replace(self, nz=0, depth=0.0) if self.nz else self

    @property
    def nr(self) -> int:
        return self.grid.n

    # --- fields and equations -----------------------------------------------------------
    @property
    def fields(self) -> tuple[str, ...]:
        """Names of the per-cell unknowns, in storage order."""
        base = ("u_s", "log_T", "x_nu")
        return base + ("u_g",) if self.effects.gas_momentum else base

    @property
    def n_fields(self) -> int:
        return len(self.fields)

    @property
    def equations(self) -> tuple[str, ...]:
        third = "equation of state" if self.nz else "radial balance"
        base = ("solids momentum", "fluctuation energy", third)
        return base + ("gas momentum",) if self.effects.gas_momentum else base

    @property
    def nu_max(self) -> float:
        """Upper bound of the solid-fraction unknown: the singularity of the chosen g0.

        Carnahan-Starling is finite up to nu = 1, so its solutions may exceed random close
        packing (0.64); that is reported as a validity warning rather than hidden behind an
        artificial bound that would leave the equations without a solution.
        """
        if self.kt.radial == "carnahan_starling":
            return 1.0
        return float(self.kt.packing)

    # --- 2D layout ----------------------------------------------------------------------
    @property
    def block_size(self) -> int:
        """Unknowns per radial cell: ``m`` (1D) or ``m (nz + 2) + 1`` (2D)."""
        return self.n_fields * (self.nz + 2) + 1 if self.nz else self.n_fields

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
        """Sparsity of a radial column's Jacobian blocks in 2D (:class:`BlockPattern`).

        Every row of cell ``(i, j)`` depends on cells ``j - 1, j, j + 1`` of the neighbouring
        columns and on ``ln p_i`` (5-point stencil, wall rows averaging two cells in z): colour
        ``3 a + j mod 3`` for field ``a`` at z cell ``j`` and one colour for ``ln p``, so
        ``C = 3 m + 1`` colours whatever ``nz``. The radial-balance row (a depth average) is
        the one dense row. Checked against ``jax.jacfwd`` in the tests.
        """
        from ...solver import BlockPattern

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
        """2D: ``Y (nr+2, M) -> (fields (m, nr+2, nz+2), lnp (nr+2,))``."""
        m, nz2 = self.n_fields, self.nz + 2
        F = Y[:, : m * nz2].reshape(Y.shape[0], m, nz2)
        return jnp.moveaxis(F, 1, 0), Y[:, -1]

    def pack(self, fields, lnp):
        """Inverse of :meth:`unpack`; ``fields`` is ``(m, nr+2, nz+2)``."""
        n = fields.shape[1]
        F = jnp.moveaxis(fields, 0, 1).reshape(n, -1)
        return jnp.concatenate([F, lnp[:, None]], axis=1)
