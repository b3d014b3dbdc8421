r"""Residual of the steady 2D (r, z) Couette cell with flat side walls (P1's problem).

Unknowns: see :mod:`.model` (per radial column ``i``: the fields ``u_s, log_T, x_nu [, u_g]``
on ``nz + 2`` cells in z, and ``ln p_i``; global ``Lambda = ln p_0``).

Equations, finite volumes on the tensor grid (radial grid of the 1D cell times a uniform grid
in z, ``dz = H / nz``), conservative and second order; all rows of cell ``(i, j)`` use only
columns ``i - 1, i, i + 1``:

- solids momentum (P1 Eq. 10 with the z stress, times r**2):
  ``[r**2 sigma_r]_r / dr + r**2 [sigma_z]_z / dz + r**2 beta (u_g - u_s) = 0`` with
  ``sigma_r = mu r d(u_s/r)/dr`` and ``sigma_z = mu du_s/dz``;
- fluctuation energy (P1 Eq. 14, times r): ``-[r q_r]_r / dr - r [q_z]_z / dz + r (P -
  Gamma_c - Phi_v + Psi) = 0`` with ``q = -kappa grad T`` and the production ``P`` the mean of
  the two face values of ``sigma_r gamma_r`` plus that of ``sigma_z gamma_z``;
- equation of state (every cell, ghosts included): ``ln p(nu, T) = ln p_i`` (dp/dz = 0);
- radial balance of the column pressure (P1 Eq. 13, one row per column, curvature effect):
  ``ln p_i - ln p_{i-1} = dr <nu u_s**2>_z / (r p)`` at face ``i - 1/2`` with ``<.>_z`` the
  depth average over the interior cells and ``p`` the geometric face mean; ``ln p_0 =
  Lambda``. Since p depends on r only, the radial balance can only hold in the depth average
  (it is exact when the flow is z-uniform) -- our reading of P1.
- gas momentum (optional, P1 Eq. 11): as solids momentum with ``mu_g`` and ``u_g``, minus
  the drag.
- global: ``sum(nu dV) / sum(dV) = nu_mean`` over the interior cells.

Walls (ghost rows; :mod:`.terms`): at the bumpy walls (ghost columns, per z cell) exactly the
1D conditions; at the flat side walls (ghost rows j = 0 and nz + 1, per r cell) the flat-wall
ratios with ``v = u_s - u_side``, ``N = p``: bottom ``sigma_z = N s``, ``q_z = Q``; top
``sigma_z = -N s``, ``-q_z = Q``, ``Q = S v - D``; gas no slip on every wall. The four corner
cells are outside every stencil: their velocity and temperature copy the neighbouring cell
in z.

Row signs follow the 1D cell (interior rows as a dissipative operator, for the pseudo-time
shift). Terms sit in named scopes; terms of effects that are off are not traced.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import residual1d
from .terms import (
    CellState, cell_fraction_and_speed, face_average, gas_viscosity, pure_gas_viscosity,
    radial_column, shear_estimate, side_speed, source_terms, strain, wall_speeds, wall_terms,
)


__all__ = ["residual_parts", "equation_scales", "ptc_mask", "make_residual", "initial_guess"]


def _assemble(interior, r_bc, z_bc, corner):
    """One field's rows on the ``(nr+2, nz+2)`` cells: interior ``(nr, nz)``, bumpy-wall rows
    ``(2, nz)``, side-wall rows ``(nr, 2)`` and corner rows ``(2, 2)``."""
    top = jnp.concatenate([corner[0, :1], r_bc[0], corner[0, 1:]])[None]
    bot = jnp.concatenate([corner[1, :1], r_bc[1], corner[1, 1:]])[None]
    mid = jnp.concatenate([z_bc[:, :1], interior, z_bc[:, 1:]], axis=1)
    return jnp.concatenate([top, mid, bot], axis=0)


def _corner_copy(a):
    """Corner rows ``a[c] - a[c +- 1 in z]`` (the corners are outside every stencil)."""
    return jnp.stack([
        jnp.stack([a[0, 0] - a[0, 1], a[0, -1] - a[0, -2]]),
        jnp.stack([a[-1, 0] - a[-1, 1], a[-1, -1] - a[-1, -2]]),
    ])


def _radial_balance(model, nu, u, lnp, Lam):
    """The column-pressure rows ``(nr + 2,)``: ``ln p_0 - Lambda``, then the radial balance
    at each face (module docstring)."""
    g = model.grid
    with jax.named_scope("radial_balance"):
        dlogp = jnp.diff(lnp)
        if model.effects.curvature:
            nu_f, u_f = face_average(nu, 0)[:, 1:-1], face_average(u, 0)[:, 1:-1]
            p_f = jnp.exp(face_average(lnp))
            nu_u2 = jnp.mean(nu_f * u_f**2, axis=1)
            dlogp = dlogp - jnp.asarray(g.centre_spacing) * nu_u2 / (jnp.asarray(g.faces) * p_f)
        return jnp.concatenate([(lnp[0] - Lam)[None], dlogp])


def _mean_solid_fraction(model, params, nu):
    """The global row: the volume mean of ``nu`` over the interior cells minus ``nu_mean``."""
    with jax.named_scope("mean_solid_fraction"):
        vol = jnp.asarray(model.grid.volumes)[:, None] * model.dz * jnp.ones((1, model.nz))
        return jnp.sum(nu[1:-1, 1:-1] * vol) / jnp.sum(vol) - params.nu_mean


def residual_parts(Y, Lam, params, model):
    """All residual pieces and intermediate quantities (for balances and diagnostics)."""
    g, ef = model.grid, model.effects
    fields, lnp = model.unpack(Y)
    s = CellState(fields, model, params)
    src = source_terms(model, params, s)
    wall, side = wall_terms(model, params, s)  # one frictional quadrature for both
    col = lambda a: radial_column(a, 2)  # noqa: E731
    dr = jnp.asarray(g.widths)
    wm_f, wm_c = col(g.momentum_weight(g.faces)), col(g.momentum_weight(g.centres))
    we_f, we_c = col(g.energy_weight(g.faces)), col(g.energy_weight(g.centres))
    dz = model.dz
    I = (slice(1, -1), slice(1, -1))  # noqa: E741  (interior cells)

    with jax.named_scope("solids_stress"):
        gam_r, gam_z = strain(model, s.u, 0), strain(model, s.u, 1)
        sig_r = face_average(s.mu, 0) * gam_r  # (nr+1, nz+2)
        sig_z = face_average(s.mu, 1) * gam_z  # (nr+2, nz+1)
        mom = (jnp.diff(wm_f * sig_r, axis=0) / dr[1:-1, None])[:, 1:-1]
        mom = mom + (wm_c * jnp.diff(sig_z, axis=1) / dz)[1:-1]
    drag = None
    if ef.gas_momentum:
        with jax.named_scope("gas_drag"):
            drag = (wm_c * src["beta"] * (s.ug - s.u))[I]
        mom = mom + drag

    with jax.named_scope("energy_flux"):
        q_r = -face_average(s.kappa, 0) * jnp.diff(s.T, axis=0) / col(g.centre_spacing)
        q_z = -face_average(s.kappa, 1) * jnp.diff(s.T, axis=1) / dz
        production = face_average(sig_r * gam_r, 0)[:, 1:-1] \
            + face_average(sig_z * gam_z, 1)[1:-1]
        sink = src["gamma_c"]
        if "phi_v" in src:
            sink = sink + src["phi_v"]
        if "psi" in src:
            sink = sink - src["psi"]
        energy = (
            -(jnp.diff(we_f * q_r, axis=0) / dr[1:-1, None])[:, 1:-1]
            - (we_c * jnp.diff(q_z, axis=1) / dz)[1:-1]
            + we_c[1:-1] * (production - sink[I])
        )

    with jax.named_scope("equation_of_state"):
        eos = jnp.log(s.p) - lnp[:, None]

    radial = _radial_balance(model, s.nu, s.u, lnp, Lam)

    # wall rows: bumpy walls per z row, side walls per r column (signs as in 1D)
    # (the bumpy-wall terms are on the nz interior z cells already)
    mom_r_bc = jnp.stack([sig_r[0, 1:-1] - wall["S"][0], sig_r[-1, 1:-1] + wall["S"][1]])
    en_r_bc = jnp.stack([q_r[0, 1:-1] - wall["Q"][0], -q_r[-1, 1:-1] - wall["Q"][1]])
    mom_z_bc = jnp.stack([sig_z[:, 0] - side["S"][0], sig_z[:, -1] + side["S"][1]], axis=1)[1:-1]
    en_z_bc = jnp.stack([q_z[:, 0] - side["Q"][0], -q_z[:, -1] - side["Q"][1]], axis=1)[1:-1]
    logT = jnp.log(s.T)

    rows = [
        _assemble(-mom, mom_r_bc, mom_z_bc, _corner_copy(s.u)),
        _assemble(-energy, en_r_bc, en_z_bc, _corner_copy(logT)),
        eos,
    ]
    parts = dict(
        state=s, wall=wall, side=side, src=src, sigma_r=sig_r, sigma_z=sig_z, gamma_r=gam_r,
        gamma_z=gam_z, q_r=q_r, q_z=q_z, lnp=lnp,
    )
    if ef.gas_momentum:
        with jax.named_scope("gas_momentum"):
            u_in, u_out = wall_speeds(params)
            tau_r = gas_viscosity(model, params, face_average(s.nu, 0)) * strain(model, s.ug, 0)
            tau_z = gas_viscosity(model, params, face_average(s.nu, 1)) * strain(model, s.ug, 1)
            gas = (jnp.diff(wm_f * tau_r, axis=0) / dr[1:-1, None])[:, 1:-1]
            gas = gas + (wm_c * jnp.diff(tau_z, axis=1) / dz)[1:-1] - drag
            ug_r = jnp.stack([s.ug[:2].mean(axis=0) - u_in, s.ug[-2:].mean(axis=0) - u_out])
            ug_z = jnp.stack([s.ug[:, :2].mean(axis=1), s.ug[:, -2:].mean(axis=1)], axis=1)
            ug_z = ug_z - side_speed(params)
            rows.append(_assemble(-gas, ug_r[:, 1:-1], ug_z[1:-1], _corner_copy(s.ug)))
            parts["tau_r"], parts["tau_z"] = tau_r, tau_z
    glob = _mean_solid_fraction(model, params, s.nu)
    parts["F_loc"] = model.pack(jnp.stack(rows), radial)
    parts["F_glob"] = glob[None]
    return parts


def equation_scales(model, params, T_ref, p_ref):
    """Per-row divisors that make the residual O(1), in the storage layout ``(nr+2, M)``
    (constants of the solve, gradient-free; the 1D scales extended to the side walls)."""
    g = model.grid
    p_ref = jax.lax.stop_gradient(p_ref)
    T_ref = jax.lax.stop_gradient(T_ref)
    rm = 0.5 * (g.r_inner + g.r_outer)
    wm = rm**2 if g.kind == "annulus" else 1.0
    we = rm if g.kind == "annulus" else 1.0
    shape = (g.n + 2, model.nz + 2)
    wall = jnp.zeros(shape, bool).at[[0, -1], :].set(True).at[:, [0, -1]].set(True)
    corner = jnp.zeros(shape, bool).at[0, 0].set(True).at[0, -1].set(True)
    corner = corner.at[-1, 0].set(True).at[-1, -1].set(True)

    def col(interior, at_wall):
        a = jnp.where(wall, at_wall, interior * jnp.ones(shape))
        return jnp.where(corner, 1.0, a)

    rows = [
        col(p_ref * wm / g.gap, p_ref),
        col(p_ref * jnp.sqrt(T_ref) * we / g.gap, p_ref * jnp.sqrt(T_ref)),
        jnp.ones(shape),
    ]
    if model.effects.gas_momentum:
        mu_g = pure_gas_viscosity(model, params, stop_gradient=True)
        rows.append(col(mu_g * wm / g.gap**2, 1.0))
    return model.pack(jnp.stack(rows), jnp.ones(g.n + 2))


def ptc_mask(model):
    """1 on the interior rows of the differential equations, 0 on wall, corner, equation of
    state and radial-balance rows; layout ``(nr+2, M)``."""
    shape = (model.nr + 2, model.nz + 2)
    inner = jnp.zeros(shape).at[1:-1, 1:-1].set(1.0)
    rows = [inner, inner, jnp.zeros(shape)]
    if model.effects.gas_momentum:
        rows.append(inner)
    return model.pack(jnp.stack(rows), jnp.zeros(model.nr + 2))


def make_residual(model):
    """``fn(Y, z, params) -> (F_loc (nr+2, M), F_glob (1,))``, each row divided by a constant
    scale (:func:`equation_scales` at the shear estimate, gradient-free), as a
    :class:`gasgrain.solver.StructuredResidual` whose ``rows`` are the radial-balance rows
    (the pattern's dense rows, scale 1) and the global row computed alone, from ``nu`` and
    ``u_s`` only: the solvers transpose those few terms instead of the whole residual."""
    from ...solver import StructuredResidual

    def fn(Y, z, params):
        T_ref, p_ref = shear_estimate(model, params)
        scales = equation_scales(model, params, T_ref, p_ref)
        parts = residual_parts(Y, z[0], params, model)
        return parts["F_loc"] / scales, parts["F_glob"]

    def rows(Y, z, params):
        fields, lnp = model.unpack(Y)
        nu, u = cell_fraction_and_speed(fields, model)
        radial = _radial_balance(model, nu, u, lnp, z[0])
        return radial[:, None], _mean_solid_fraction(model, params, nu)[None]

    return StructuredResidual(fn, rows)


def initial_guess(model, params, Y1=None, z1=None):
    """The 1D guess (or a given 1D state ``Y1 (nr+2, m), z1``) extended uniformly in z, with
    the column pressures from the equation of state; ``(Y0, z0)``."""
    radial = model.radial()
    if Y1 is None:
        Y1, z1 = residual1d.initial_guess(radial, params)
    fields = jnp.broadcast_to(Y1.T[:, :, None], (model.n_fields, model.nr + 2, model.nz + 2))
    s = CellState.from_rows(Y1, radial, params)
    return model.pack(fields, jnp.log(s.p)), jnp.asarray(z1)
