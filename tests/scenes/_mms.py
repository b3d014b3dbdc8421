"""Manufactured solutions for the 1D Couette-cell residual (test helper, not a test module).

Method of manufactured solutions (Roache 2002, J. Fluids Eng. 124, 4; Salari & Knupp 2000,
SAND2000-1444): pick smooth exact fields ``u_s*(r), T*(r), nu*(r), u_g*(r)``, evaluate the
*continuous* residual of every equation of :mod:`gasgrain.scenes.couette_residual` at them
(fluxes differentiated by jax autodiff, e.g. ``d/dr (r**2 sigma*)``), average it over each
finite volume by Gauss-Legendre quadrature, and subtract it, with the solver's equation
scales, from the discrete residual. The exact fields then solve the continuous problem, and
the discrete solution approaches them at the order of the scheme.

Rows of ``F_loc`` (``couette_residual`` conventions; cell 0 and ``n + 1`` are ghosts):

- interior rows ``1..n`` of solids momentum, fluctuation energy and gas momentum carry the
  sign ``-(...)`` of a dissipative operator: the source is ``-`` the cell average of
  ``d(r^2 sigma)/dr + r^2 beta (u_g - u_s)``, ``-d(r q)/dr + r (mu gamma^2 - Gamma_c - Phi_v
  + Psi)`` and ``d(r^2 tau)/dr - r^2 beta (u_g - u_s)`` (P1 Eqs. 10, 14, 11; PHYSICS.md §5.2);
- ghost rows hold the wall conditions at the bump-centre planes (PHYSICS.md §6.1, §6.4):
  ``sigma - S``, ``q - Q`` (inner) and ``sigma + S``, ``-q - Q`` (outer), ``u_g - u_wall``;
  their source is the continuous value at the wall (wall model evaluated at the exact wall
  values, so the test checks the discretisation, not the wall model);
- radial balance row ``i >= 1``: the integral of ``d ln p/dr - nu u^2/(r p)`` (P1 Eq. 13) from
  centre ``i - 1`` to centre ``i``; row 0, ``ln p_0 - Lambda``, gets no source (the exact
  ``Lambda`` is ``ln p*`` at the inner ghost centre);
- the mean-solid-fraction constraint: ``nu_mean`` is set to the exact volume mean.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gasgrain.scenes.couette_model import CouetteModel, CouetteParams
from gasgrain.scenes.couette_residual import (
    CellState,
    equation_scales,
    gas_viscosity,
    make_residual,
    shear_estimate,
    source_terms,
    wall_speeds,
    wall_terms,
)


N_GAUSS = 4  # Gauss-Legendre nodes per cell: quadrature error O(h**8), far below O(h**2)


def exact_primitives(r, r_in, gap):
    """Smooth exact fields ``(u_s, T, nu, u_g)`` on ``r in [r_in, r_in + gap]`` (and a little
    beyond, for the ghosts): slip at both walls, ``T > 0``, ``0.24 < nu < 0.40``,
    ``u_g != u_s``."""
    s = (r - r_in) / gap
    u = 0.4 - 0.8 * s + 0.06 * jnp.sin(np.pi * s)
    T = 0.015 * (1.0 + 0.3 * jnp.cos(np.pi * s) + 0.1 * s**2)
    nu = 0.32 + 0.08 * jnp.sin(np.pi * s + 0.5)
    ug = u + 0.004 * jnp.cos(np.pi * s) + 0.002 * s
    return u, T, nu, ug


def unknowns(model: CouetteModel, r):
    """Unknowns ``Y`` (rows at the points ``r``) of the exact fields, model layout."""
    g = model.grid
    u, T, nu, ug = exact_primitives(jnp.asarray(r), g.r_inner, g.gap)
    cols = [u, jnp.log(T), jnp.log(nu / (model.nu_max - nu))]
    if model.effects.gas_momentum:
        cols.append(ug)
    return jnp.stack(cols, axis=-1)


def _state(model, params, r):
    """CellState of the exact fields at the points ``r`` (1D array)."""
    return CellState(unknowns(model, r), model, params)


def _strain(model, f, r):
    """Continuous strain ``r d(f/r)/dr`` (annulus) or ``df/dr`` (planar) of a scalar field."""
    if model.grid.kind == "annulus":
        return r * jax.grad(lambda x: f(x) / x)(r)
    return jax.grad(f)(r)


def point_residuals(model: CouetteModel, params: CouetteParams, r):
    """Continuous residuals of the interior equations at one point ``r`` (scalar), in the
    sign of the discrete interior rows (``-`` operator for the PDEs; radial as written)."""
    g, ef = model.grid, model.effects
    wm = (lambda x: x**2) if g.kind == "annulus" else (lambda x: 1.0 + 0.0 * x)
    we = (lambda x: x) if g.kind == "annulus" else (lambda x: 1.0 + 0.0 * x)
    col = {name: i for i, name in enumerate(model.fields)}

    def st(x):
        return _state(model, params, jnp.reshape(x, (1,)))

    def field(name):
        return lambda x: unknowns(model, jnp.reshape(x, (1,)))[0, col[name]]

    u_f = field("u_s")

    def sigma(x):
        return st(x).mu[0] * _strain(model, u_f, x)

    def q(x):
        return -st(x).kappa[0] * jax.grad(lambda y: st(y).T[0])(x)

    s = st(r)
    src = source_terms(model, params, s)
    gam = _strain(model, u_f, r)
    mom = jax.grad(lambda x: wm(x) * sigma(x))(r)
    sink = src["gamma_c"][0]
    if "phi_v" in src:
        sink = sink + src["phi_v"][0]
    if "psi" in src:
        sink = sink - src["psi"][0]
    energy = -jax.grad(lambda x: we(x) * q(x))(r) + we(r) * (s.mu[0] * gam**2 - sink)
    radial = jax.grad(lambda x: jnp.log(st(x).p[0]))(r)
    if ef.curvature:
        radial = radial - s.nu[0] * s.u[0] ** 2 / (r * s.p[0])
    out = {"mom": None, "energy": -energy, "radial": radial}
    if ef.gas_momentum:
        drag = wm(r) * src["beta"][0] * (s.ug[0] - s.u[0])
        mom = mom + drag

        def tau(x):
            nu = st(x).nu
            return gas_viscosity(params, model, nu)[0] * _strain(model, field("u_g"), x)

        out["gas"] = -(jax.grad(lambda x: wm(x) * tau(x))(r) - drag)
    out["mom"] = -mom
    return out


def wall_residuals(model: CouetteModel, params: CouetteParams):
    """Continuous wall-condition residuals ``(mom, energy[, gas])``, each ``(2,)`` (inner,
    outer), in the form of the discrete ghost rows."""
    g = model.grid
    rw = jnp.asarray([g.r_inner, g.r_inner, g.r_outer, g.r_outer])
    s = _state(model, params, rw)
    wall = wall_terms(model, params, s)  # means of equal pairs: the exact wall values
    col = {name: i for i, name in enumerate(model.fields)}

    def sigma(x):
        f = lambda y: unknowns(model, jnp.reshape(y, (1,)))[0, col["u_s"]]  # noqa: E731
        return _state(model, params, jnp.reshape(x, (1,))).mu[0] * _strain(model, f, x)

    def q(x):
        T = lambda y: _state(model, params, jnp.reshape(y, (1,))).T[0]  # noqa: E731
        return -_state(model, params, jnp.reshape(x, (1,))).kappa[0] * jax.grad(T)(x)

    r_in, r_out = jnp.asarray(g.r_inner), jnp.asarray(g.r_outer)
    mom = jnp.stack([sigma(r_in) - wall["S"][0], sigma(r_out) + wall["S"][1]])
    energy = jnp.stack([q(r_in) - wall["Q"][0], -q(r_out) - wall["Q"][1]])
    out = {"mom": mom, "energy": energy}
    if model.effects.gas_momentum:
        u_in, u_out = wall_speeds(params)
        ug = s.ug
        out["gas"] = jnp.stack([ug[0] - u_in, ug[-1] - u_out])
    return out


def _gauss(a, b, n=N_GAUSS):
    """Nodes ``(cells, n)`` and weights ``(cells, n)`` for the mean over each ``[a, b]``."""
    x, w = np.polynomial.legendre.leggauss(n)
    a, b = np.asarray(a)[:, None], np.asarray(b)[:, None]
    nodes = 0.5 * (a + b) + 0.5 * (b - a) * x[None, :]
    return nodes, np.broadcast_to(0.5 * w[None, :], nodes.shape)


def exact_mean_nu(model: CouetteModel):
    """Volume mean of ``nu*`` over the gap (weight ``r`` for the annulus), by quadrature."""
    g = model.grid
    nodes, w = _gauss([g.r_inner], [g.r_outer], 32)
    nu = exact_primitives(jnp.asarray(nodes), g.r_inner, g.gap)[2]
    vol = nodes if g.kind == "annulus" else np.ones_like(nodes)
    return float(jnp.sum(w * vol * nu) / np.sum(w * vol))


def sources(model: CouetteModel, params: CouetteParams):
    """Manufactured sources in ``F_loc`` layout ``(n + 2, m)``, not yet scaled."""
    g, n = model.grid, model.grid.n
    names = ["mom", "energy", "radial"] + (["gas"] if model.effects.gas_momentum else [])
    pr = jax.jit(jax.vmap(lambda x: point_residuals(model, params, x)))
    # interior PDE rows: cell means
    nodes, w = _gauss(g.faces[:-1], g.faces[1:])
    cell = pr(jnp.asarray(nodes.ravel()))
    # radial rows: integrals between neighbouring centres
    rnodes, rw = _gauss(g.centres[:-1], g.centres[1:])
    rad = pr(jnp.asarray(rnodes.ravel()))["radial"].reshape(rnodes.shape)
    wall = wall_residuals(model, params)
    cols = []
    for name in names:
        if name == "radial":
            integral = jnp.sum(rw * rad, axis=1) * np.diff(g.centres)
            cols.append(jnp.concatenate([jnp.zeros(1), integral]))
            continue
        mean = jnp.sum(w * cell[name].reshape(nodes.shape), axis=1)
        cols.append(jnp.concatenate([wall[name][:1], mean, wall[name][1:]]))
    return jnp.stack(cols, axis=1)


def exact_state(model: CouetteModel, params: CouetteParams):
    """``(Y*, z*)`` at the cell centres (ghosts included) and ``Lambda* = ln p*(r_0)``."""
    Y = unknowns(model, jnp.asarray(model.grid.centres))
    s = CellState(Y, model, params)
    return Y, jnp.log(s.p[:1])


def mms_residual(model: CouetteModel):
    """``fn(Y, z, (params, S)) -> (F_loc - S / scales, F_glob)``: the solver residual with the
    manufactured source ``S`` (from :func:`sources`) divided by the same equation scales as
    :func:`gasgrain.scenes.couette_residual.make_residual` uses."""
    fn = make_residual(model)

    def fn_mms(Y, z, args):
        params, S = args
        T_ref, p_ref = shear_estimate(model, params)
        F_loc, F_glob = fn(Y, z, params)
        return F_loc - S / equation_scales(model, params, T_ref, p_ref), F_glob

    return fn_mms


def errors(model: CouetteModel, Y, Y_exact):
    """Max-norm errors of the primitive fields over the interior cells, per field."""
    out = {}
    for j, name in enumerate(model.fields):
        out[name] = float(jnp.max(jnp.abs(Y[1:-1, j] - Y_exact[1:-1, j])))
    return out


def observed_order(ns, errs):
    """Least-squares slope of ``-log(err)`` against ``log(n)``."""
    return float(-np.polyfit(np.log(np.asarray(ns, float)), np.log(np.asarray(errs)), 1)[0])
