r"""Residual of the steady 1D Couette cell (P1 Eqs. 10-14; radial profile, no side walls).

Unknowns (``CouetteModel.fields``) on ``n + 2`` cells (a ghost beyond each wall):
``u_s`` (azimuthal solids velocity), ``log_T`` (granular temperature, positive by
construction), ``x_nu`` (solid fraction through ``nu = nu_max sigmoid(x_nu)``, so
``0 < nu < nu_max``), and ``u_g`` (gas velocity) when gas momentum is on; one global unknown
``Lambda = ln p`` at the inner ghost, which the mean-solid-fraction constraint fixes.

Equations, one per field and cell, finite volumes (conservative, second order):

- solids momentum (P1 Eq. 10, times r**2): ``[r**2 sigma]_faces / dr + r**2 beta (u_g - u_s) = 0``
  with ``sigma = mu r d(u_s/r)/dr``;
- fluctuation energy (P1 Eq. 14): ``-[r q]_faces / dr + r (sigma gamma - Gamma_c(e_eff) - Phi_v
  + Psi) = 0``, ``q = -kappa dT/dr``, production from the two face values of ``sigma gamma``;
- radial balance (P1 Eq. 13): ``d ln p/dr = nu u_s**2 / (r p)`` across each face (curvature
  effect), ``p = p(nu, T)`` from the closures, ``ln p_0 = Lambda`` at the inner ghost;
- gas momentum (P1 Eq. 11): ``[r**2 tau]_faces / dr - r**2 beta (u_g - u_s) = 0``.
- global: ``sum(nu V) / sum(V) = nu_mean``.

Wall conditions at the bump-centre planes (ghost-cell rows; :mod:`.terms`): inner wall
``sigma = N s``, outer wall ``sigma = -N s`` (the wall force on the flow opposes the slip);
energy flux into the flow ``Q = S v - D`` (inner: ``q = Q``; outer: ``-q = Q``); gas no slip.

Each term sits in a ``jax.named_scope`` named after its physics, and terms of effects that are
off are never traced (a dry scene's jaxpr holds no ``gas_`` scope).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .terms import (
    CellState, bumpy_wall_terms, cell_fraction_and_speed, face_average, gas_viscosity,
    pure_gas_viscosity, shear_estimate, source_terms, strain, wall_speeds,
)


__all__ = ["residual_parts", "equation_scales", "ptc_mask", "make_residual", "initial_guess"]


def residual_parts(Y, Lam, params, model):
    """All residual pieces and the intermediate quantities (for balances and diagnostics)."""
    g = model.grid
    s = CellState.from_rows(Y, model, params)
    wall = bumpy_wall_terms(model, params, s)
    src = source_terms(model, params, s)
    rf, rc, dr = g.faces, g.centres, g.widths
    wm_f, wm_c = g.momentum_weight(rf), g.momentum_weight(rc)
    we_f, we_c = g.energy_weight(rf), g.energy_weight(rc)

    with jax.named_scope("solids_stress"):
        gam = strain(model, s.u)
        sigma = face_average(s.mu) * gam  # (n+1,)
        flux_m = wm_f * sigma
        mom = (flux_m[1:] - flux_m[:-1]) / dr[1:-1]
    drag = None
    if model.effects.gas_momentum:
        with jax.named_scope("gas_drag"):
            drag = wm_c[1:-1] * src["beta"][1:-1] * (s.ug - s.u)[1:-1]
        mom = mom + drag

    with jax.named_scope("energy_flux"):
        q = -face_average(s.kappa) * jnp.diff(s.T) / g.centre_spacing  # radial flux density
        flux_e = we_f * q
        production = face_average(sigma * gam)
        sink = src["gamma_c"]
        if "phi_v" in src:
            sink = sink + src["phi_v"]
        if "psi" in src:
            sink = sink - src["psi"]
        energy = -(flux_e[1:] - flux_e[:-1]) / dr[1:-1] + we_c[1:-1] * (production - sink[1:-1])

    with jax.named_scope("radial_balance"):
        dlogp = jnp.diff(jnp.log(s.p))
        if model.effects.curvature:
            nu_f, u_f = face_average(s.nu), face_average(s.u)
            p_f = jnp.exp(face_average(jnp.log(s.p)))
            dlogp = dlogp - g.centre_spacing * nu_f * u_f**2 / (rf * p_f)
        radial = jnp.concatenate([(jnp.log(s.p[0]) - Lam)[None], dlogp])

    # wall rows (ghost cells)
    mom_bc = jnp.stack([sigma[0] - wall["S"][0], sigma[-1] + wall["S"][1]])
    energy_bc = jnp.stack([q[0] - wall["Q"][0], -q[-1] - wall["Q"][1]])

    parts = dict(state=s, wall=wall, src=src, sigma=sigma, gamma=gam, q=q)
    # interior rows carry the sign of a dissipative operator (-(mu u')' ...), so that
    # pseudo-transient continuation dy/dt = -F is stable
    cols = [
        jnp.concatenate([mom_bc[:1], -mom, mom_bc[1:]]),
        jnp.concatenate([energy_bc[:1], -energy, energy_bc[1:]]),
        radial,
    ]
    if model.effects.gas_momentum:
        with jax.named_scope("gas_momentum"):
            u_in, u_out = wall_speeds(params)
            tau = gas_viscosity(model, params, face_average(s.nu)) * strain(model, s.ug)
            flux_g = wm_f * tau
            gas = (flux_g[1:] - flux_g[:-1]) / dr[1:-1] - drag
            gas_bc = jnp.stack([s.ug[:2].mean() - u_in, s.ug[-2:].mean() - u_out])
            cols.append(jnp.concatenate([gas_bc[:1], -gas, gas_bc[1:]]))
            parts["tau"] = tau
    glob = _mean_solid_fraction(model, params, s.nu)
    parts["F_loc"] = jnp.stack(cols, axis=1)
    parts["F_glob"] = glob[None]
    return parts


def equation_scales(model, params, T_ref, p_ref):
    """Per-equation divisors that make the residual O(1) (constants for the solve)."""
    g = model.grid
    p_ref = jax.lax.stop_gradient(p_ref)
    T_ref = jax.lax.stop_gradient(T_ref)
    rm = 0.5 * (g.r_inner + g.r_outer)
    wm = rm**2 if g.kind == "annulus" else 1.0
    we = rm if g.kind == "annulus" else 1.0
    mom = p_ref * wm / g.gap * jnp.ones(g.n + 2)
    mom = mom.at[0].set(p_ref).at[-1].set(p_ref)
    en = p_ref * jnp.sqrt(T_ref) * we / g.gap * jnp.ones(g.n + 2)
    en = en.at[0].set(p_ref * jnp.sqrt(T_ref)).at[-1].set(p_ref * jnp.sqrt(T_ref))
    cols = [mom, en, jnp.ones(g.n + 2)]
    if model.effects.gas_momentum:
        mu_g = pure_gas_viscosity(model, params, stop_gradient=True)
        gs = mu_g * wm / g.gap**2 * jnp.ones(g.n + 2)
        cols.append(gs.at[0].set(1.0).at[-1].set(1.0))
    return jnp.stack(cols, axis=1)


def ptc_mask(model):
    """1 on the interior rows of the differential equations (those that get the pseudo-time
    shift of pseudo-transient continuation), 0 on wall rows and on the radial balance."""
    n = model.grid.n
    col = jnp.ones(n + 2).at[0].set(0.0).at[-1].set(0.0)
    cols = [col, col, jnp.zeros(n + 2)]
    if model.effects.gas_momentum:
        cols.append(col)
    return jnp.stack(cols, axis=1)


def _mean_solid_fraction(model, params, nu):
    """The global row: the volume mean of ``nu`` over the interior cells minus ``nu_mean``."""
    with jax.named_scope("mean_solid_fraction"):
        vol = model.grid.volumes
        return jnp.sum(nu[1:-1] * vol) / vol.sum() - params.nu_mean


def make_residual(model):
    """``fn(Y, z, params) -> (F_loc, F_glob)`` for the structured solver, each equation
    divided by a constant scale (from :func:`shear_estimate`, gradient-free), as a
    :class:`gasgrain.solver.StructuredResidual` whose ``rows`` is the global row alone (from
    ``nu`` only): the solvers transpose that one term instead of the whole residual."""
    from ...solver import StructuredResidual

    def fn(Y, z, params):
        T_ref, p_ref = shear_estimate(model, params)
        scales = equation_scales(model, params, T_ref, p_ref)
        parts = residual_parts(Y, z[0], params, model)
        return parts["F_loc"] / scales, parts["F_glob"]

    def rows(Y, z, params):
        nu, _ = cell_fraction_and_speed(Y.T, model)
        return jnp.zeros((Y.shape[0], 0), Y.dtype), _mean_solid_fraction(model, params, nu)[None]

    return StructuredResidual(fn, rows)


def initial_guess(model, params):
    """Linear velocity between the walls (at half the wall speeds: bumps slip), uniform
    T from the shear estimate, uniform nu_mean; ``(Y0, z0)``."""
    g = model.grid
    T0, p0 = shear_estimate(model, params)
    u_in, u_out = wall_speeds(params)
    frac = (g.centres - g.r_inner) / g.gap
    u0 = 0.5 * (u_in + (u_out - u_in) * frac) + 0.25 * (u_in + u_out)
    nu0 = params.nu_mean * jnp.ones(g.n + 2)
    x0 = jnp.log(nu0 / (model.nu_max - nu0))
    cols = [u0, jnp.log(T0) * jnp.ones(g.n + 2), x0]
    if model.effects.gas_momentum:
        cols.append(u_in + (u_out - u_in) * frac)
    Y0 = jnp.stack(cols, axis=1)
    return Y0, jnp.log(p0)[None]
