"""Global torque and power audits of a 2D (r, z) Couette solution (PHYSICS.md §7).

Dimensionless units of :mod:`couette2d_model`; every quantity is per radian (annulus; multiply
by 2 pi for a full turn) and per unit depth (divided by the depth H, so that a z-uniform 2D
cell reports the numbers of the 1D cell); for the planar cell per unit area of bumpy wall.

- torque on the flow: bumpy walls ``M_w = r_w**2 <F_w>_z`` and side walls
  ``M_side = (1/H) sum_i r_i**2 (F_bottom + F_top)_i dr_i`` with ``F`` the wall traction on
  solids plus gas (along theta; solids: ``-S``, opposing the slip). Steady state:
  ``M_inner + M_outer + M_side = 0``; the conservative scheme closes it to round-off.
- power: work of all walls ``sum_w r_w <F_w>_z u_w + (1/H) sum_i r_i (F_b + F_t)_i u_side dr_i``
  equals ``int (Gamma_c + Phi_v + mu_g gamma_g**2 + beta |u_g - u_s|**2 - Psi) dV / H`` plus
  the wall dissipation ``D`` of the bumps and of the side walls. It closes to
  discretisation error (second order).
"""

from __future__ import annotations

import jax.numpy as jnp

from .couette_residual import gas_viscosity, wall_speeds
from .couette2d_model import Couette2DModel
from .couette2d_residual import _strain_r, _strain_z, residual_parts, side_speed


__all__ = ["balances"]


def balances(Y, z, params, model: Couette2DModel) -> dict:
    """Torque and power audit (dimensionless scalars), keys as in ``summary.json``."""
    b, P = model.base, params.base
    g = b.grid
    parts = residual_parts(Y, z[0], params, model)
    s, wall, side, src = parts["state"], parts["wall"], parts["side"], parts["src"]
    I = (slice(1, -1), slice(1, -1))  # noqa: E741
    ann = g.kind == "annulus"
    r_w = jnp.array([g.r_inner, g.r_outer]) if ann else jnp.ones(2)
    rc = jnp.asarray(g.centres[1:-1])
    dr = jnp.asarray(g.widths[1:-1])
    wm_c = rc**2 if ann else jnp.ones_like(rc)
    we_c = rc if ann else jnp.ones_like(rc)
    vol = (we_c * dr)[:, None] * (model.dz / model.depth) * jnp.ones((1, model.nz))

    F_w = -wall["S"][:, 1:-1]  # (2, nz): bumpy walls, solids
    F_sw = -side["S"][:, 1:-1]  # (2, nr): side walls, solids
    diss_gas = jnp.asarray(0.0)
    diss_drag = jnp.asarray(0.0)
    if b.effects.gas_momentum:
        tau_r, tau_z = parts["tau_r"], parts["tau_z"]
        F_w = F_w + jnp.stack([-tau_r[0], tau_r[-1]])[:, 1:-1]
        F_sw = F_sw + jnp.stack([-tau_z[:, 0], tau_z[:, -1]])[:, 1:-1]
        mug_r = gas_viscosity(P, b, 0.5 * (s.nu[1:] + s.nu[:-1]))
        mug_z = gas_viscosity(P, b, 0.5 * (s.nu[:, 1:] + s.nu[:, :-1]))
        pr = mug_r * _strain_r(model, s.ug) ** 2
        pz = mug_z * _strain_z(model, s.ug) ** 2
        heat = 0.5 * (pr[1:] + pr[:-1])[:, 1:-1] + 0.5 * (pz[:, 1:] + pz[:, :-1])[1:-1]
        diss_gas = jnp.sum(heat * vol)
        drag_heat = src["beta"] * (s.ug - s.u) ** 2
        if "psi" in src:
            drag_heat = drag_heat - src["psi"]
        diss_drag = jnp.sum(drag_heat[I] * vol)
    u_in, u_out = wall_speeds(P)
    speeds = jnp.stack([u_in, u_out])
    F_w_mean = jnp.mean(F_w, axis=1)
    torque = r_w**2 * F_w_mean if ann else F_w_mean
    lever_side = (wm_c * dr) / model.depth
    torque_side = jnp.sum(lever_side * (F_sw[0] + F_sw[1]))
    power_bumps = jnp.sum((r_w if ann else jnp.ones(2)) * F_w_mean * speeds)
    power_side = jnp.sum((we_c * dr / model.depth) * (F_sw[0] + F_sw[1])) * side_speed(params)
    power_in = power_bumps + power_side
    diss_c = jnp.sum(src["gamma_c"][I] * vol)
    diss_v = jnp.sum(src["phi_v"][I] * vol) if "phi_v" in src else jnp.asarray(0.0)
    diss_w = jnp.sum((r_w if ann else jnp.ones(2)) * jnp.mean(wall["D"][:, 1:-1], axis=1))
    diss_sw = jnp.sum((we_c * dr / model.depth) * (side["D"][0] + side["D"][1])[1:-1])
    total = diss_c + diss_v + diss_gas + diss_drag + diss_w + diss_sw
    scale_t = jnp.maximum(jnp.maximum(jnp.abs(torque[0]), jnp.abs(torque[1])), jnp.abs(torque_side))
    return dict(
        torque_inner=torque[0],
        torque_outer=torque[1],
        torque_side_walls=torque_side,
        torque_imbalance_rel=jnp.abs(torque[0] + torque[1] + torque_side) / scale_t,
        power_in=power_in,
        power_side_walls=power_side,
        dissipation_collisional=diss_c,
        dissipation_viscous=diss_v,
        dissipation_gas=diss_gas,
        dissipation_drag=diss_drag,
        dissipation_walls=diss_w,
        dissipation_side_walls=diss_sw,
        power_imbalance_rel=jnp.abs(power_in - total) / jnp.abs(power_in),
    )
