r"""Terms and operators shared by the 1D and 2D residuals of the Couette cell.

closures -> **terms** -> residual: everything here is written once for both dimensions.
Arrays are cell arrays with the radial index first (``(n + 2,)`` in 1D, ``(nr + 2, nz + 2)``
in 2D, ghosts included); ``axis = 0`` is r, ``axis = 1`` is z.

- :class:`CellState` -- primitive fields from the unknowns (``nu = nu_max sigmoid(x_nu)``,
  ``T = exp(log_T)``) and the pointwise closures (g0, p, mu, kappa).
- :func:`face_average`, :func:`strain` -- second-order face values and the face strain
  ``r d(u/r)/dr`` (annulus) / ``du/dx`` (planar) or ``du/dz``.
- :func:`relaxation_time`, :func:`gas_viscosity` -- tau_s* = St W and mu_g* = 1/(18 tau_s*)
  (Sangani et al. 1996; P1 Eq. 8), derived here only.
- :func:`source_terms` -- collisional dissipation Gamma_c(e_eff) (Jenkins & Richman 1985,
  friction through e_eff), viscous dissipation Phi_v = 3 nu T R_diss / tau_s (Sangani et al.
  1996, P1 Eqs. 7-8), Koch-Sangani drag coefficient and slip production (Koch & Sangani
  1999).
- :func:`wall_values`, :func:`wall_exchange`, :func:`bumpy_wall_terms`,
  :func:`side_wall_terms` -- wall values as ghost/neighbour means, slip ``v = u_s - u_wall``,
  ``N = p``, ``xi = v / sqrt T``, the wall model's ``S/N(xi)`` and ``D/(N sqrt T)(xi)``, and
  the shear force ``S``, dissipation ``D`` and energy flux into the flow ``Q = S v - D``:
  bumpy walls (Richman 1988; Jenkins 1992 friction; P1 Eqs. 15-16) and flat side walls
  (Jenkins 1992; Jenkins & Louge 1997).
- :func:`shear_estimate` -- homogeneous-shear temperature that seeds Newton and sets the
  residual scales (Jenkins & Richman 1985 coefficients).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ...closures import koch_sangani, sangani
from ...closures.friction import rotational_temperature_ratio
from ...walls import bumpy_and_flat_wall_ratios, bumpy_wall_ratios, flat_wall_ratios


__all__ = [
    "CellState", "face_average", "strain", "wall_speeds", "side_speed", "relaxation_time",
    "gas_viscosity", "source_terms", "wall_values", "wall_exchange", "bumpy_wall_terms",
    "side_wall_terms", "wall_terms", "shear_estimate", "radial_column", "cell_fraction_and_speed",
]


def face_average(a, axis: int = 0):
    """``(a[k] + a[k+1]) / 2`` along ``axis`` (second-order face value)."""
    n = a.shape[axis]
    lo = jax.lax.slice_in_dim(a, 0, n - 1, axis=axis)
    hi = jax.lax.slice_in_dim(a, 1, n, axis=axis)
    return 0.5 * (hi + lo)


def radial_column(a, ndim: int):
    """A radial-grid array ``(k,)`` shaped to broadcast against ``ndim``-D cell arrays."""
    return jnp.reshape(jnp.asarray(a), (-1,) + (1,) * (ndim - 1))


def cell_fraction_and_speed(fields, model):
    """Solid fraction ``nu = nu_max sigmoid(x_nu)`` and solids speed ``u_s`` of the unknowns
    ``fields (m, ...)``, as :class:`CellState` decodes them (without the closures)."""
    idx = {name: i for i, name in enumerate(model.fields)}
    return model.nu_max * jax.nn.sigmoid(fields[idx["x_nu"]]), fields[idx["u_s"]]


class CellState:
    """Primitive fields decoded from the unknowns, and the pointwise closures.

    ``fields`` is ``(m, ...)`` in the model's field order (1D: ``Y.T``; 2D: the unpacked
    fields). The closures are evaluated on the flattened cells and reshaped.
    """

    def __init__(self, fields, model, params):
        idx = {name: i for i, name in enumerate(model.fields)}
        self.shape = fields.shape[1:]
        flat = fields.reshape(fields.shape[0], -1)
        nu, u = cell_fraction_and_speed(flat, model)
        T = jnp.exp(flat[idx["log_T"]])
        ug = flat[idx["u_g"]] if "u_g" in idx else None
        kt = model.kt
        with jax.named_scope("closures"):
            g0 = kt.g0(nu)
            p = kt.pressure(nu, T, params.e)
            mu = kt.shear_viscosity(nu, T, params.e)
            kappa = kt.conductivity(nu, T, params.e)
        self.flat = dict(u=u, T=T, nu=nu, ug=ug, g0=g0, p=p, mu=mu, kappa=kappa)
        for name, v in self.flat.items():
            setattr(self, name, None if v is None else v.reshape(self.shape))

    @classmethod
    def from_rows(cls, Y, model, params):
        """The state of 1D unknowns ``Y (n, m)`` (one row per cell)."""
        return cls(Y.T, model, params)


def wall_speeds(params):
    """Bumpy-wall speeds in units of dU = |inner - outer|."""
    du = jnp.abs(params.inner_speed - params.outer_speed)
    return params.inner_speed / du, params.outer_speed / du


def side_speed(params):
    """Side-wall speed in units of dU."""
    return params.side_speed / jnp.abs(params.inner_speed - params.outer_speed)


def relaxation_time(model, params, stop_gradient: bool = False):
    """tau_s* = St W: the definition of the cell Stokes number St = tau_s dU / W."""
    St = jax.lax.stop_gradient(params.stokes) if stop_gradient else params.stokes
    return St * model.grid.gap


def pure_gas_viscosity(model, params, stop_gradient: bool = False):
    """mu_g* from tau_s = rho_s d**2 / (18 mu_g) (:func:`gasgrain.closures.sangani.
    relaxation_time`; the relation is symmetric in tau_s and mu_g at rho_s = d = 1)."""
    return sangani.relaxation_time(1.0, 1.0, relaxation_time(model, params, stop_gradient))


def gas_viscosity(model, params, nu_face):
    """Gas viscosity at faces: mu_g*, or (1 - nu) mu_g* (``gas.viscosity_model``)."""
    mu_g = pure_gas_viscosity(model, params)
    if model.gas_viscosity_model == "volume_fraction":
        return mu_g * (1.0 - nu_face)
    return mu_g * jnp.ones_like(nu_face)


def strain(model, u, axis: int = 0):
    """Face strain: ``r d(u/r)/dr`` (annulus) or ``du/dx`` (planar) across r (axis 0,
    ``(n+1, ...)``), or ``du/dz`` across z (axis 1, ``(..., nz+1)``)."""
    if axis == 1:
        return jnp.diff(u, axis=1) / model.dz
    g = model.grid
    hs = radial_column(g.centre_spacing, u.ndim)
    if g.kind == "annulus":
        rf, rc = radial_column(g.faces, u.ndim), radial_column(g.centres, u.ndim)
        return rf * jnp.diff(u / rc, axis=0) / hs
    return jnp.diff(u, axis=0) / hs


def source_terms(model, params, s: CellState):
    """Cell sources of the fluctuation energy (``gamma_c``, ``phi_v``, ``psi``) and the
    interphase drag coefficient ``beta``, shaped as the cells; only the effects that are on."""
    kt, f = model.kt, s.flat
    out = {}
    with jax.named_scope("collisional_dissipation"):
        e_eff = kt.effective_restitution(params.e, params.mu_f)
        out["gamma_c"] = kt.collisional_dissipation(f["nu"], f["T"], e_eff)
    if model.effects.gas_dissipation:
        with jax.named_scope("gas_dissipation"):
            r_diss = sangani.r_diss(
                f["nu"], f["g0"], k1_coeffs=params.k1, log_eps_m=params.log_eps_m,
                rdiss_scale=params.rdiss_scale,
            )
            out["phi_v"] = sangani.viscous_dissipation(f["nu"], f["T"], r_diss,
                                                       relaxation_time(model, params))
    if model.effects.gas_momentum:
        mu_g = pure_gas_viscosity(model, params)
        with jax.named_scope("gas_drag"):
            out["beta"] = koch_sangani.drag_coefficient(f["nu"], mu_g)
        if model.effects.slip_production:
            with jax.named_scope("gas_slip_production"):
                out["psi"] = koch_sangani.slip_production(
                    f["nu"], f["T"], f["ug"] - f["u"], f["g0"], mu_g)
    return {k: v.reshape(s.shape) for k, v in out.items()}


def _pair(a, axis):
    """Means over the two cells at each end of ``axis``: ``(2,) + other axes``."""
    n = a.shape[axis]
    lo = jax.lax.slice_in_dim(a, 0, 2, axis=axis).mean(axis=axis)
    hi = jax.lax.slice_in_dim(a, n - 2, n, axis=axis).mean(axis=axis)
    return jnp.stack([lo, hi])


def wall_values(s: CellState, axis: int):
    """Wall values (ghost/neighbour means) at the two walls across ``axis``: ``u_w``,
    ``T_w`` and ``N_w`` (geometric mean of p), each ``(2,) + the other axes``."""
    return dict(u_w=_pair(s.u, axis), T_w=_pair(s.T, axis),
                N_w=jnp.exp(_pair(jnp.log(s.p), axis)))


def wall_exchange(w: dict, v, s_ratio, d_ratio) -> dict:
    """``w`` plus slip ``v``, shear force ``S = N S/N`` (signed, along the slip), dissipation
    ``D = N sqrt(T) D/(N sqrt T)`` and energy flux into the flow ``Q = S v - D``."""
    S = w["N_w"] * s_ratio
    D = w["N_w"] * jnp.sqrt(w["T_w"]) * d_ratio
    return dict(w, v=v, S=S, D=D, Q=S * v - D)


def contact_kwargs(contact_model: str, params, bc) -> dict:
    """``contact_model`` and ``spin_ratio`` of a frictional wall average: with
    ``"spin_fluctuation"`` the rotational temperature slaved to T in the bulk, Θ/T =
    :func:`~gasgrain.closures.friction.rotational_temperature_ratio` of the grains' (e, μ_f)
    (docs/physics.md §3.4, §6.5); ``"translational_only"`` traces no spin term at all."""
    if contact_model == "translational_only":
        return {}
    return dict(contact_model=contact_model,
                spin_ratio=bc(rotational_temperature_ratio(params.e, params.mu_f)))


def _bumpy_inputs(model, params, s: CellState):
    """Wall values, slip ``v``, ``xi = v / sqrt(T)`` and the :func:`bumpy_wall_ratios`
    keywords of the inner (index 0) and outer (1) bumpy walls."""
    w = wall_values(s, 0)
    if w["u_w"].ndim > 1 and model.nz > 0 and w["u_w"].shape[1] == model.nz + 2:  # a grid
        w = {k: a[:, 1:-1] for k, a in w.items()}
    u_in, u_out = wall_speeds(params)
    speeds = jnp.stack([u_in, u_out])
    v = w["u_w"] - speeds.reshape((2,) + (1,) * (w["u_w"].ndim - 1))
    with jax.named_scope("bumpy_walls"):
        xi = v / jnp.sqrt(w["T_w"])
    bc = (lambda a: jnp.broadcast_to(a, xi.shape)) if xi.ndim > 1 else (lambda a: a)
    kw = dict(e_w=bc(params.e_w), theta_b=model.theta_b, mu_w=bc(params.mu_w),
              beta0_w=bc(params.beta0_w), friction=model.effects.bump_friction,
              large_slip=model.effects.large_slip,
              **contact_kwargs(model.bump_contact_model, params, bc))
    return w, v, xi, kw


def _side_inputs(model, params, s: CellState):
    """Wall values, slip, ``xi`` and the :func:`flat_wall_ratios` keywords of the bottom
    (index 0, z = 0) and top (1, z = H) side walls."""
    w = wall_values(s, 1)
    v = w["u_w"] - side_speed(params)
    with jax.named_scope("side_walls"):
        xi = v / jnp.sqrt(w["T_w"])
        bc = lambda a: jnp.broadcast_to(a, xi.shape)  # noqa: E731  (flat.py needs equal ranks)
        kw = dict(e_w=bc(params.e_sw), mu_w=bc(params.mu_sw), beta0_w=bc(params.beta0_sw),
                  model=model.side_model,
                  **contact_kwargs(model.side_contact_model, params, bc))
        if model.side_model == "sliding":
            # sgn(v) smoothed over the slip where the all-sticking stress (2/7)(1 + beta0)
            # sqrt(2/pi) xi / (1 + e) N (Jenkins 1992) reaches the Coulomb limit mu N: below
            # it contacts stick, so "all sliding" has no meaning there, and a sharper sign
            # makes Newton cycle at the zero-slip line of the side walls.
            xi_stick = 3.5 * params.mu_sw * (1.0 + params.e_sw) / (
                (1.0 + params.beta0_sw) * jnp.sqrt(2.0 / jnp.pi))
            kw["sign_width"] = jnp.maximum(xi_stick, 1e-2)
    return w, v, xi, kw


def bumpy_wall_terms(model, params, s: CellState) -> dict:
    """Inner (index 0) and outer (1) bumpy walls: arrays ``(2,)`` (1D) or ``(2, nz)`` (2D: the
    interior z cells; the corner cells of the ghost columns have no wall rows, residual2d)."""
    w, v, xi, kw = _bumpy_inputs(model, params, s)
    with jax.named_scope("bumpy_walls"):
        s_ratio, d_ratio = bumpy_wall_ratios(xi, **kw)
    return wall_exchange(w, v, s_ratio, d_ratio)


def side_wall_terms(model, params, s: CellState) -> dict:
    """Bottom (index 0, z = 0) and top (1, z = H) flat side walls, arrays ``(2, nr + 2)``."""
    w, v, xi, kw = _side_inputs(model, params, s)
    with jax.named_scope("side_walls"):
        s_ratio, d_ratio = flat_wall_ratios(xi, **kw)
    return wall_exchange(w, v, s_ratio, d_ratio)


def wall_terms(model, params, s: CellState) -> tuple[dict, dict]:
    """``(bumpy_wall_terms, side_wall_terms)`` of the 2D cell, equal to them, with one
    frictional collision average for the contacts of both walls
    (:func:`gasgrain.walls.bumpy_and_flat_wall_ratios`): one copy of the costliest graph
    in the compiled programs instead of two."""
    wb, vb, xib, kwb = _bumpy_inputs(model, params, s)
    ws, vs, xis, kws = _side_inputs(model, params, s)
    with jax.named_scope("walls"):
        (sb, db), (ss, ds) = bumpy_and_flat_wall_ratios(xib, kwb, xis, kws)
    return wall_exchange(wb, vb, sb, db), wall_exchange(ws, vs, ss, ds)


def shear_estimate(model, params):
    """Homogeneous-shear estimate of T at nu_mean and shear rate dU/W.

    Solves b s**2 + c s - a = 0 with the Jenkins-Richman (1985) coefficients, whatever
    closures the scene uses: this only seeds Newton and sets the residual scales.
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
