"""Residual of the steady 1D Couette cell: closures -> terms -> residual (PHYSICS.md §5.2, §6).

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

Wall conditions at the bump-centre planes (ghost-cell rows; PHYSICS.md §6): with wall values
as ghost/neighbour means, slip ``v = u_s - u_wall``, ``N = p``, ``xi = v / sqrt(T)``, and the
wall model's ``s = S/N(xi)`` and ``dd = D/(N sqrt T)(xi)``:
inner wall ``sigma = N s``, outer wall ``sigma = -N s`` (the wall force on the flow opposes the
slip); energy flux into the flow ``Q = S v - D`` (inner: ``q = Q``; outer: ``-q = Q``); gas
no slip (PHYSICS.md §6.4).

Each term sits in a ``jax.named_scope`` named after its physics, and terms of effects that are
off are never traced (a dry scene's jaxpr holds no ``gas_`` scope).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..closures import koch_sangani, sangani
from ..walls import bumpy_wall_ratios
from .couette_model import CouetteModel, CouetteParams


def _avg(a):
    return 0.5 * (a[1:] + a[:-1])


class CellState:
    """Primitive fields decoded from the unknowns, and derived cell quantities."""

    def __init__(self, Y, model: CouetteModel, params: CouetteParams):
        idx = {name: i for i, name in enumerate(model.fields)}
        self.u = Y[:, idx["u_s"]]
        self.T = jnp.exp(Y[:, idx["log_T"]])
        self.nu = model.nu_max * jax.nn.sigmoid(Y[:, idx["x_nu"]])
        self.ug = Y[:, idx["u_g"]] if "u_g" in idx else None
        kt = model.kt
        with jax.named_scope("closures"):
            self.g0 = kt.g0(self.nu)
            self.p = kt.pressure(self.nu, self.T, params.e)
            self.mu = kt.shear_viscosity(self.nu, self.T, params.e)
            self.kappa = kt.conductivity(self.nu, self.T, params.e)


def wall_speeds(params: CouetteParams):
    """Wall speeds in units of dU = |inner - outer|."""
    du = jnp.abs(params.inner_speed - params.outer_speed)
    return params.inner_speed / du, params.outer_speed / du


def gas_viscosity(params: CouetteParams, model: CouetteModel, nu_face):
    """mu_g* = 1/(18 St W) (PHYSICS.md §1), optionally times (1 - nu) (§4.3 option)."""
    mu_g = 1.0 / (18.0 * params.stokes * model.grid.gap)
    if model.gas_viscosity_model == "volume_fraction":
        return mu_g * (1.0 - nu_face)
    return mu_g * jnp.ones_like(nu_face)


def strain(model: CouetteModel, u):
    """Face strain: r d(u/r)/dr (annulus) or du/dx (planar), ``(n+1,)``."""
    g = model.grid
    if g.kind == "annulus":
        return g.faces * jnp.diff(u / g.centres) / g.centre_spacing
    return jnp.diff(u) / g.centre_spacing


def wall_terms(model: CouetteModel, params: CouetteParams, s: CellState):
    """Wall values and wall-model ratios at the inner (index 0) and outer (1) walls."""
    u_in, u_out = wall_speeds(params)
    sl = [slice(0, 2), slice(-2, None)]
    u_w = jnp.stack([s.u[k].mean() for k in sl])
    T_w = jnp.stack([s.T[k].mean() for k in sl])
    N_w = jnp.stack([jnp.exp(jnp.log(s.p[k]).mean()) for k in sl])
    v = u_w - jnp.stack([u_in, u_out])
    xi = v / jnp.sqrt(T_w)
    with jax.named_scope("bumpy_walls"):
        s_ratio, d_ratio = bumpy_wall_ratios(
            xi,
            e_w=params.e_w,
            theta_b=model.theta_b,
            mu_w=params.mu_w,
            beta0_w=params.beta0_w,
            friction=model.effects.bump_friction,
            large_slip=model.effects.large_slip,
        )
    S = N_w * s_ratio  # signed, along the slip
    D = N_w * jnp.sqrt(T_w) * d_ratio
    return dict(u_w=u_w, T_w=T_w, N_w=N_w, v=v, S=S, D=D, Q=S * v - D)


def source_terms(model: CouetteModel, params: CouetteParams, s: CellState):
    """Cell sources of the fluctuation energy and the interphase drag coefficient."""
    kt = model.kt
    out = {}
    with jax.named_scope("collisional_dissipation"):
        e_eff = kt.effective_restitution(params.e, params.mu_f)
        out["gamma_c"] = kt.collisional_dissipation(s.nu, s.T, e_eff)
    tau_s = params.stokes * model.grid.gap
    if model.effects.gas_dissipation:
        with jax.named_scope("gas_dissipation"):
            r_diss = sangani.r_diss(
                s.nu, s.g0, k1_coeffs=params.k1, log_eps_m=params.log_eps_m,
                rdiss_scale=params.rdiss_scale,
            )
            out["phi_v"] = sangani.viscous_dissipation(s.nu, s.T, r_diss, tau_s)
    if model.effects.gas_momentum:
        with jax.named_scope("gas_drag"):
            mu_g = 1.0 / (18.0 * tau_s)
            out["beta"] = koch_sangani.drag_coefficient(s.nu, mu_g)
        if model.effects.slip_production:
            with jax.named_scope("gas_slip_production"):
                out["psi"] = koch_sangani.slip_production(s.nu, s.T, s.ug - s.u, s.g0, mu_g)
    return out


def residual_parts(Y, Lam, params: CouetteParams, model: CouetteModel):
    """All residual pieces and the intermediate quantities (for balances and diagnostics)."""
    g = model.grid
    s = CellState(Y, model, params)
    wall = wall_terms(model, params, s)
    src = source_terms(model, params, s)
    rf, rc, dr = g.faces, g.centres, g.widths
    wm_f, wm_c = g.momentum_weight(rf), g.momentum_weight(rc)
    we_f, we_c = g.energy_weight(rf), g.energy_weight(rc)

    with jax.named_scope("solids_stress"):
        gam = strain(model, s.u)
        sigma = _avg(s.mu) * gam  # (n+1,)
        flux_m = wm_f * sigma
        mom = (flux_m[1:] - flux_m[:-1]) / dr[1:-1]
    drag = None
    if model.effects.gas_momentum:
        with jax.named_scope("gas_drag"):
            drag = wm_c[1:-1] * src["beta"][1:-1] * (s.ug - s.u)[1:-1]
        mom = mom + drag

    with jax.named_scope("energy_flux"):
        q = -_avg(s.kappa) * jnp.diff(s.T) / g.centre_spacing  # radial flux density
        flux_e = we_f * q
        prod_f = sigma * gam
        production = 0.5 * (prod_f[1:] + prod_f[:-1])
        sink = src["gamma_c"]
        if "phi_v" in src:
            sink = sink + src["phi_v"]
        if "psi" in src:
            sink = sink - src["psi"]
        energy = -(flux_e[1:] - flux_e[:-1]) / dr[1:-1] + we_c[1:-1] * (production - sink[1:-1])

    with jax.named_scope("radial_balance"):
        dlogp = jnp.diff(jnp.log(s.p))
        if model.effects.curvature:
            nu_f, u_f = _avg(s.nu), _avg(s.u)
            p_f = jnp.exp(_avg(jnp.log(s.p)))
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
            tau = gas_viscosity(params, model, _avg(s.nu)) * strain(model, s.ug)
            flux_g = wm_f * tau
            gas = (flux_g[1:] - flux_g[:-1]) / dr[1:-1] - drag
            gas_bc = jnp.stack([s.ug[:2].mean() - u_in, s.ug[-2:].mean() - u_out])
            cols.append(jnp.concatenate([gas_bc[:1], -gas, gas_bc[1:]]))
            parts["tau"] = tau
    with jax.named_scope("mean_solid_fraction"):
        vol = g.volumes
        glob = jnp.sum(s.nu[1:-1] * vol) / vol.sum() - params.nu_mean
    parts["F_loc"] = jnp.stack(cols, axis=1)
    parts["F_glob"] = glob[None]
    return parts


def equation_scales(model: CouetteModel, params: CouetteParams, T_ref, p_ref):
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
        mu_g = 1.0 / (18.0 * jax.lax.stop_gradient(params.stokes) * g.gap)
        gs = mu_g * wm / g.gap**2 * jnp.ones(g.n + 2)
        cols.append(gs.at[0].set(1.0).at[-1].set(1.0))
    return jnp.stack(cols, axis=1)


def shear_estimate(model: CouetteModel, params: CouetteParams):
    """Homogeneous-shear estimate of T at nu_mean and shear rate dU/W (PHYSICS.md §5.1).

    Solves b s**2 + c s - a = 0 with the Jenkins-Richman coefficients, whatever closures the
    scene uses: this only seeds Newton and sets the residual scales.
    """
    nu = params.nu_mean
    G = nu * model.kt.g0(nu)
    J = 1.0 + (jnp.pi / 12.0) * (1.0 + 5.0 / (8.0 * G)) ** 2
    a = 8.0 * nu * G * J / (5.0 * jnp.sqrt(jnp.pi))
    e_eff = model.kt.effective_restitution(params.e, params.mu_f)
    b = 24.0 * (1.0 - jnp.clip(e_eff, 0.0, 0.999)) * nu * G / jnp.sqrt(jnp.pi)
    c = 0.0
    if model.effects.gas_dissipation:
        c = 3.0 * nu * 2.0 / params.stokes  # R_diss ~ 2 is enough for a seed
    s = (-c + jnp.sqrt(c**2 + 4.0 * a * b)) / (2.0 * b)
    T = (s / model.grid.gap) ** 2
    return T, model.kt.pressure(nu, T, params.e)


def ptc_mask(model: CouetteModel):
    """1 on the interior rows of the differential equations (those that get the pseudo-time
    shift of pseudo-transient continuation), 0 on wall rows and on the radial balance."""
    n = model.grid.n
    col = jnp.ones(n + 2).at[0].set(0.0).at[-1].set(0.0)
    cols = [col, col, jnp.zeros(n + 2)]
    if model.effects.gas_momentum:
        cols.append(col)
    return jnp.stack(cols, axis=1)


def make_residual(model: CouetteModel):
    """``fn(Y, z, params) -> (F_loc, F_glob)`` for the structured solver, each equation
    divided by a constant scale (from :func:`shear_estimate`, gradient-free)."""

    def fn(Y, z, params):
        T_ref, p_ref = shear_estimate(model, params)
        scales = equation_scales(model, params, T_ref, p_ref)
        parts = residual_parts(Y, z[0], params, model)
        return parts["F_loc"] / scales, parts["F_glob"]

    return fn


def initial_guess(model: CouetteModel, params: CouetteParams):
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
