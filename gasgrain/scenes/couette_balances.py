"""Global torque and power audits of a 1D Couette solution (PHYSICS.md §7).

Per unit depth, in the dimensionless units of :mod:`couette_model` (torque by rho_s dU**2 d**3
per unit depth over 2 pi ... see below). For the annulus every quantity is per radian and per
unit depth (multiply by 2 pi for a full turn); for the planar cell per unit area of wall:

- torque on the flow by each wall: ``M = r_w**2 F_w`` with ``F_w`` the wall traction on solids
  plus gas (planar: ``M = F_w``, a force); steady state requires ``M_inner + M_outer = 0``
  (no side walls in 1D). The discrete scheme is conservative, so this closes to the solver
  tolerance.
- power delivered by the walls ``sum_w r_w F_w u_w`` equals the dissipation
  ``int (Gamma_c + Phi_v + mu_g gamma_g**2 + beta |u_g - u_s|**2 - Psi) r dr + sum_w r_w D_w``;
  it closes to discretisation error (second order).
"""

from __future__ import annotations

import jax.numpy as jnp

from .couette_model import CouetteModel
from .couette_residual import gas_viscosity, residual_parts, strain, wall_speeds


def _integrate(model: CouetteModel, cell_values):
    """Midpoint rule over interior cells, weight r dr (annulus) or dx (planar)."""
    return jnp.sum(cell_values[1:-1] * model.grid.volumes)


def balances(Y, z, params, model: CouetteModel) -> dict:
    """Torque and power audit (dimensionless floats), keys as in ``summary.json``."""
    g = model.grid
    parts = residual_parts(Y, z[0], params, model)
    s, wall, src = parts["state"], parts["wall"], parts["src"]
    u_in, u_out = wall_speeds(params)
    r_w = jnp.array([g.r_inner, g.r_outer]) if g.kind == "annulus" else jnp.ones(2)
    wm = r_w**2 if g.kind == "annulus" else jnp.ones(2)
    we = r_w if g.kind == "annulus" else jnp.ones(2)
    # traction on the flow along theta: solids oppose the slip at both walls
    F_s = -wall["S"]
    F_g = jnp.zeros(2)
    diss_gas = jnp.asarray(0.0)
    diss_drag = jnp.asarray(0.0)
    if model.effects.gas_momentum:
        tau = parts["tau"]
        F_g = jnp.stack([-tau[0], tau[-1]])
        nu_f = 0.5 * (s.nu[1:] + s.nu[:-1])
        mug = gas_viscosity(params, model, nu_f)
        gam_g = strain(model, s.ug)
        prod_g_f = mug * gam_g**2
        diss_gas = _integrate(model, jnp.concatenate([jnp.zeros(1), 0.5 * (prod_g_f[1:] + prod_g_f[:-1]), jnp.zeros(1)]))
        slip2 = (s.ug - s.u) ** 2
        drag_heat = src["beta"] * slip2
        if "psi" in src:
            drag_heat = drag_heat - src["psi"]
        diss_drag = _integrate(model, drag_heat)
    torque = wm * (F_s + F_g)
    speeds = jnp.stack([u_in, u_out])
    power_in = jnp.sum(we * (F_s + F_g) * speeds)
    diss_c = _integrate(model, src["gamma_c"])
    diss_v = _integrate(model, src["phi_v"]) if "phi_v" in src else jnp.asarray(0.0)
    diss_w = jnp.sum(we * wall["D"])
    total = diss_c + diss_v + diss_gas + diss_drag + diss_w
    scale_t = jnp.maximum(jnp.abs(torque[0]), jnp.abs(torque[1]))
    return dict(
        torque_inner=torque[0],
        torque_outer=torque[1],
        torque_side_walls=jnp.asarray(0.0),
        torque_imbalance_rel=jnp.abs(torque[0] + torque[1]) / scale_t,
        power_in=power_in,
        dissipation_collisional=diss_c,
        dissipation_viscous=diss_v,
        dissipation_gas=diss_gas,
        dissipation_drag=diss_drag,
        dissipation_walls=diss_w,
        power_imbalance_rel=jnp.abs(power_in - total) / jnp.abs(power_in),
    )
