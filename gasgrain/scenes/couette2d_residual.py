r"""Residual of the steady 2D (r, z) Couette cell (PHYSICS.md §5.2, §6.1, §6.2, §6.4).

Unknowns: see :mod:`couette2d_model` (per radial column ``i``: the fields ``u_s, log_T, x_nu
[, u_g]`` on ``nz + 2`` cells in z, and ``ln p_i``; global ``Lambda = ln p_0``).

Equations, finite volumes on the tensor grid (radial grid of the 1D cell times a uniform grid
in z, ``dz = H / nz``), conservative and second order; all rows of cell ``(i, j)`` use only
columns ``i - 1, i, i + 1``:

- solids momentum (PHYSICS §5.2, times r**2):
  ``[r**2 sigma_r]_r / dr + r**2 [sigma_z]_z / dz + r**2 beta (u_g - u_s) = 0`` with
  ``sigma_r = mu r d(u_s/r)/dr`` and ``sigma_z = mu du_s/dz``;
- fluctuation energy (times r): ``-[r q_r]_r / dr - r [q_z]_z / dz + r (P - Gamma_c - Phi_v
  + Psi) = 0`` with ``q = -kappa grad T`` and the production ``P`` the mean of the two face
  values of ``sigma_r gamma_r`` plus that of ``sigma_z gamma_z``;
- equation of state (every cell, ghosts included): ``ln p(nu, T) = ln p_i`` (∂p/∂z = 0);
- radial balance of the column pressure (one row per column, curvature effect):
  ``ln p_i - ln p_{i-1} = dr <nu u_s**2>_z / (r p)`` at face ``i - 1/2`` with ``<.>_z`` the
  depth average over the interior cells and ``p`` the geometric face mean; ``ln p_0 =
  Lambda``. Since p depends on r only, PHYSICS §5.2's ``∂_r p = nu u_s**2 / r`` can only hold
  in the depth average (it is exact when the flow is z-uniform) — our reading of P1.
- gas momentum (optional): as solids momentum with ``mu_g`` and ``u_g``, minus the drag.
- global: ``sum(nu dV) / sum(dV) = nu_mean`` over the interior cells.

Walls (ghost rows): at the bumpy walls (ghost columns, per z cell) exactly the 1D conditions
(:mod:`couette_residual`); at the flat side walls (ghost rows j = 0 and nz + 1, per r cell) the
flat-wall ratios of :func:`gasgrain.walls.flat_wall_ratios` with ``v = u_s - u_side``, ``N =
p``: bottom ``sigma_z = N s``, ``q_z = Q``; top ``sigma_z = -N s``, ``-q_z = Q``,
``Q = S v - D``; gas no slip on every wall (§6.4). The four corner cells are outside every
stencil: their velocity and temperature copy the neighbouring cell in z.

Row signs follow the 1D cell (interior rows as a dissipative operator, for the pseudo-time
shift). Terms sit in named scopes; terms of effects that are off are not traced.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..walls import bumpy_wall_ratios, flat_wall_ratios
from .couette_model import CouetteParams
from .couette_residual import (
    CellState, gas_viscosity, initial_guess as initial_guess_1d, shear_estimate, source_terms,
    wall_speeds,
)
from .couette2d_model import Couette2DModel, Couette2DParams


__all__ = ["residual_parts", "make_residual", "initial_guess", "ptc_mask", "side_speed"]


def _avg0(a):
    return 0.5 * (a[1:] + a[:-1])


def _avg1(a):
    return 0.5 * (a[:, 1:] + a[:, :-1])


class _Flat:
    """Reshape helper: the 1D :class:`CellState` evaluated on the flattened 2D cells."""

    def __init__(self, fields, model: Couette2DModel, params: CouetteParams):
        m, n, nz2 = fields.shape
        self.shape = (n, nz2)
        Yf = jnp.moveaxis(fields, 0, -1).reshape(n * nz2, m)
        self.flat = CellState(Yf, model.base, params)
        for name in ("u", "T", "nu", "ug", "g0", "p", "mu", "kappa"):
            v = getattr(self.flat, name)
            setattr(self, name, None if v is None else v.reshape(self.shape))


def side_speed(params: Couette2DParams):
    """Side-wall speed in units of dU."""
    P = params.base
    return params.side_speed / jnp.abs(P.inner_speed - P.outer_speed)


def side_wall_terms(model: Couette2DModel, params: Couette2DParams, s):
    """Wall values and flat-wall ratios at the bottom (index 0) and top (1) side walls,
    each ``(2, nr + 2)``."""
    sl = [slice(0, 2), slice(-2, None)]
    u_w = jnp.stack([s.u[:, k].mean(axis=1) for k in sl])
    T_w = jnp.stack([s.T[:, k].mean(axis=1) for k in sl])
    N_w = jnp.stack([jnp.exp(jnp.log(s.p[:, k]).mean(axis=1)) for k in sl])
    v = u_w - side_speed(params)
    with jax.named_scope("side_walls"):
        xi = v / jnp.sqrt(T_w)
        bc = lambda a: jnp.broadcast_to(a, xi.shape)  # noqa: E731  (flat.py needs equal ranks)
        kw = {}
        if model.side_model == "sliding":
            # sgn(v) smoothed over the slip where the all-sticking stress (2/7)(1 + beta0)
            # sqrt(2/pi) xi / (1 + e) N (PHYSICS.md §6.2) reaches the Coulomb limit mu N: below
            # it contacts stick, so "all sliding" has no meaning there, and a sharper sign
            # makes Newton cycle at the zero-slip line of the side walls.
            xi_stick = 3.5 * params.mu_sw * (1.0 + params.e_sw) / (
                (1.0 + params.beta0_sw) * jnp.sqrt(2.0 / jnp.pi))
            kw["sign_width"] = jnp.maximum(xi_stick, 1e-2)
        s_ratio, d_ratio = flat_wall_ratios(
            xi, e_w=bc(params.e_sw), mu_w=bc(params.mu_sw), beta0_w=bc(params.beta0_sw),
            model=model.side_model, **kw,
        )
    S = N_w * s_ratio
    D = N_w * jnp.sqrt(T_w) * d_ratio
    return dict(u_w=u_w, T_w=T_w, N_w=N_w, v=v, S=S, D=D, Q=S * v - D)


def bumpy_wall_terms(model: Couette2DModel, P: CouetteParams, s):
    """The 1D bumpy-wall terms (:func:`couette_residual.wall_terms`) for every z row:
    index 0 inner, 1 outer wall; arrays ``(2, nz + 2)``."""
    u_in, u_out = wall_speeds(P)
    sl = [slice(0, 2), slice(-2, None)]
    u_w = jnp.stack([s.u[k].mean(axis=0) for k in sl])
    T_w = jnp.stack([s.T[k].mean(axis=0) for k in sl])
    N_w = jnp.stack([jnp.exp(jnp.log(s.p[k]).mean(axis=0)) for k in sl])
    v = u_w - jnp.stack([u_in, u_out])[:, None]
    with jax.named_scope("bumpy_walls"):
        xi = v / jnp.sqrt(T_w)
        bc = lambda a: jnp.broadcast_to(a, xi.shape)  # noqa: E731
        s_ratio, d_ratio = bumpy_wall_ratios(
            xi, e_w=bc(P.e_w), theta_b=model.base.theta_b, mu_w=bc(P.mu_w),
            beta0_w=bc(P.beta0_w), friction=model.base.effects.bump_friction,
            large_slip=model.base.effects.large_slip,
        )
    S = N_w * s_ratio
    D = N_w * jnp.sqrt(T_w) * d_ratio
    return dict(u_w=u_w, T_w=T_w, N_w=N_w, v=v, S=S, D=D, Q=S * v - D)


def _strain_r(model: Couette2DModel, u):
    """Radial face strain ``r d(u/r)/dr`` (annulus) or ``du/dx`` (planar), ``(nr+1, nz+2)``."""
    g = model.base.grid
    hs = jnp.asarray(g.centre_spacing)[:, None]
    if g.kind == "annulus":
        rf, rc = jnp.asarray(g.faces)[:, None], jnp.asarray(g.centres)[:, None]
        return rf * jnp.diff(u / rc, axis=0) / hs
    return jnp.diff(u, axis=0) / hs


def _strain_z(model: Couette2DModel, u):
    """Face strain ``du/dz`` across the z faces, ``(nr+2, nz+1)``."""
    return jnp.diff(u, axis=1) / model.dz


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


def residual_parts(Y, Lam, params: Couette2DParams, model: Couette2DModel):
    """All residual pieces and intermediate quantities (for balances and diagnostics)."""
    P, b = params.base, model.base
    g, ef = b.grid, b.effects
    fields, lnp = model.unpack(Y)
    s = _Flat(fields, model, P)
    src = {k: v.reshape(s.shape) for k, v in source_terms(b, P, s.flat).items()}
    wall = bumpy_wall_terms(model, P, s)
    side = side_wall_terms(model, params, s)
    rf, rc, dr = (jnp.asarray(a) for a in (g.faces, g.centres, g.widths))
    wm_f, wm_c = jnp.asarray(g.momentum_weight(g.faces)), jnp.asarray(g.momentum_weight(g.centres))
    we_f, we_c = jnp.asarray(g.energy_weight(g.faces)), jnp.asarray(g.energy_weight(g.centres))
    dz = model.dz
    I = (slice(1, -1), slice(1, -1))  # noqa: E741  (interior cells)

    with jax.named_scope("solids_stress"):
        gam_r, gam_z = _strain_r(model, s.u), _strain_z(model, s.u)
        sig_r = _avg0(s.mu) * gam_r  # (nr+1, nz+2)
        sig_z = _avg1(s.mu) * gam_z  # (nr+2, nz+1)
        flux_r = wm_f[:, None] * sig_r
        mom = (jnp.diff(flux_r, axis=0) / dr[1:-1, None])[:, 1:-1]
        mom = mom + (wm_c[:, None] * jnp.diff(sig_z, axis=1) / dz)[1:-1]
    drag = None
    if ef.gas_momentum:
        with jax.named_scope("gas_drag"):
            drag = (wm_c[:, None] * src["beta"] * (s.ug - s.u))[I]
        mom = mom + drag

    with jax.named_scope("energy_flux"):
        q_r = -_avg0(s.kappa) * jnp.diff(s.T, axis=0) / jnp.asarray(g.centre_spacing)[:, None]
        q_z = -_avg1(s.kappa) * jnp.diff(s.T, axis=1) / dz
        prod_r, prod_z = sig_r * gam_r, sig_z * gam_z
        production = _avg0(prod_r)[:, 1:-1] + _avg1(prod_z)[1:-1]
        sink = src["gamma_c"]
        if "phi_v" in src:
            sink = sink + src["phi_v"]
        if "psi" in src:
            sink = sink - src["psi"]
        energy = (
            -(jnp.diff(we_f[:, None] * q_r, axis=0) / dr[1:-1, None])[:, 1:-1]
            - (we_c[:, None] * jnp.diff(q_z, axis=1) / dz)[1:-1]
            + we_c[1:-1, None] * (production - sink[I])
        )

    with jax.named_scope("equation_of_state"):
        eos = jnp.log(s.p) - lnp[:, None]

    with jax.named_scope("radial_balance"):
        dlogp = jnp.diff(lnp)
        if ef.curvature:
            nu_f, u_f = _avg0(s.nu)[:, 1:-1], _avg0(s.u)[:, 1:-1]
            p_f = jnp.exp(_avg0(lnp))
            nu_u2 = jnp.mean(nu_f * u_f**2, axis=1)
            dlogp = dlogp - jnp.asarray(g.centre_spacing) * nu_u2 / (rf * p_f)
        radial = jnp.concatenate([(lnp[0] - Lam)[None], dlogp])

    # wall rows: bumpy walls per z row, side walls per r column (signs as in 1D)
    mom_r_bc = jnp.stack([sig_r[0] - wall["S"][0], sig_r[-1] + wall["S"][1]])[:, 1:-1]
    en_r_bc = jnp.stack([q_r[0] - wall["Q"][0], -q_r[-1] - wall["Q"][1]])[:, 1:-1]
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
            u_in, u_out = wall_speeds(P)
            tau_r = gas_viscosity(P, b, _avg0(s.nu)) * _strain_r(model, s.ug)
            tau_z = gas_viscosity(P, b, _avg1(s.nu)) * _strain_z(model, s.ug)
            gas = (jnp.diff(wm_f[:, None] * tau_r, axis=0) / dr[1:-1, None])[:, 1:-1]
            gas = gas + (wm_c[:, None] * jnp.diff(tau_z, axis=1) / dz)[1:-1] - drag
            ug_r = jnp.stack([s.ug[:2].mean(axis=0) - u_in, s.ug[-2:].mean(axis=0) - u_out])
            ug_z = jnp.stack([s.ug[:, :2].mean(axis=1), s.ug[:, -2:].mean(axis=1)], axis=1)
            ug_z = ug_z - side_speed(params)
            rows.append(_assemble(-gas, ug_r[:, 1:-1], ug_z[1:-1], _corner_copy(s.ug)))
            parts["tau_r"], parts["tau_z"] = tau_r, tau_z
    with jax.named_scope("mean_solid_fraction"):
        vol = jnp.asarray(g.volumes)[:, None] * dz * jnp.ones((1, model.nz))
        glob = jnp.sum(s.nu[I] * vol) / jnp.sum(vol) - P.nu_mean
    parts["F_loc"] = model.pack(jnp.stack(rows), radial)
    parts["F_glob"] = glob[None]
    return parts


def equation_scales(model: Couette2DModel, params: Couette2DParams, T_ref, p_ref):
    """Per-row divisors that make the residual O(1), in the storage layout ``(nr+2, M)``
    (constants of the solve, gradient-free; the 1D scales extended to the side walls)."""
    g, b = model.base.grid, model.base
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
    if b.effects.gas_momentum:
        mu_g = 1.0 / (18.0 * jax.lax.stop_gradient(params.base.stokes) * g.gap)
        rows.append(col(mu_g * wm / g.gap**2, 1.0))
    return model.pack(jnp.stack(rows), jnp.ones(g.n + 2))


def ptc_mask(model: Couette2DModel):
    """1 on the interior rows of the differential equations, 0 on wall, corner, equation of
    state and radial-balance rows; layout ``(nr+2, M)``."""
    shape = (model.nr + 2, model.nz + 2)
    inner = jnp.zeros(shape).at[1:-1, 1:-1].set(1.0)
    rows = [inner, inner, jnp.zeros(shape)]
    if model.base.effects.gas_momentum:
        rows.append(inner)
    return model.pack(jnp.stack(rows), jnp.zeros(model.nr + 2))


def make_residual(model: Couette2DModel):
    """``fn(Y, z, params) -> (F_loc (nr+2, M), F_glob (1,))``, each row divided by a constant
    scale (:func:`equation_scales` at the shear estimate, gradient-free)."""

    def fn(Y, z, params):
        T_ref, p_ref = shear_estimate(model.base, params.base)
        scales = equation_scales(model, params, T_ref, p_ref)
        parts = residual_parts(Y, z[0], params, model)
        return parts["F_loc"] / scales, parts["F_glob"]

    return fn


def initial_guess(model: Couette2DModel, params: Couette2DParams, Y1=None, z1=None):
    """The 1D guess (or a given 1D state ``Y1 (nr+2, m), z1``) extended uniformly in z, with
    the column pressures from the equation of state; ``(Y0, z0)``."""
    b = model.base
    if Y1 is None:
        Y1, z1 = initial_guess_1d(b, params.base)
    fields = jnp.broadcast_to(Y1.T[:, :, None], (b.n_fields, b.grid.n + 2, model.nz + 2))
    s = CellState(Y1, b, params.base)
    return model.pack(fields, jnp.log(s.p)), jnp.asarray(z1)
