r"""Global torque and power audits of a Couette solution, 1D or 2D.

Dimensionless units of :mod:`.model`. For the annulus every quantity is per radian (multiply
by 2 pi for a full turn) and per unit depth (2D: divided by the depth H, so that a z-uniform
2D cell reports the numbers of the 1D cell); for the planar cell per unit area of bumpy wall.

- torque on the flow: bumpy walls ``M_w = r_w**2 <F_w>_z`` (planar: ``<F_w>_z``, a force),
  2D side walls ``M_side = (1/H) sum_i r_i**2 (F_bottom + F_top)_i dr_i``, with ``F`` the wall
  traction on solids plus gas along theta (solids: ``-S``, opposing the slip). Steady state
  requires ``M_inner + M_outer + M_side = 0``; the conservative scheme closes it to the
  solver tolerance.
- power: the work of all walls ``sum_w r_w <F_w>_z u_w`` (+ side walls) equals the
  dissipation ``int (Gamma_c + Phi_v + mu_g gamma_g**2 + beta |u_g - u_s|**2 - Psi) dV`` plus
  the wall dissipation ``D`` of the bumps (and side walls). It closes to discretisation
  error (second order).
"""

from __future__ import annotations

import jax.numpy as jnp

from . import residual1d, residual2d
from .terms import face_average, gas_viscosity, side_speed, strain, wall_speeds


__all__ = ["balances"]


def balances(Y, z, params, model) -> dict:
    """Torque and power audit (dimensionless scalars), keys as in ``summary.json``."""
    g = model.grid
    residual = residual2d if model.nz else residual1d
    parts = residual.residual_parts(Y, z[0], params, model)
    s, wall, src = parts["state"], parts["wall"], parts["src"]
    ann = g.kind == "annulus"
    r_w = jnp.array([g.r_inner, g.r_outer]) if ann else jnp.ones(2)
    we_w = r_w if ann else jnp.ones(2)
    rc, dr = jnp.asarray(g.centres[1:-1]), jnp.asarray(g.widths[1:-1])
    we_c = rc if ann else jnp.ones_like(rc)
    if model.nz:
        I = (slice(1, -1), slice(1, -1))  # noqa: E741
        vol = (we_c * dr)[:, None] * (model.dz / model.depth) * jnp.ones((1, model.nz))
        F_w = -wall["S"]  # (2, nz): bumpy walls, solids
        D_w = jnp.mean(wall["D"], axis=1)
    else:
        I = slice(1, -1)
        vol = jnp.asarray(g.volumes)
        F_w = -wall["S"]
        D_w = wall["D"]
    integrate = lambda a: jnp.sum(a[I] * vol)  # noqa: E731
    diss_gas = jnp.asarray(0.0)
    diss_drag = jnp.asarray(0.0)
    ef = model.effects
    if ef.gas_momentum:
        if model.nz:
            tau_r, tau_z = parts["tau_r"], parts["tau_z"]
            F_w = F_w + jnp.stack([-tau_r[0], tau_r[-1]])[:, 1:-1]
            pr = gas_viscosity(model, params, face_average(s.nu, 0)) * strain(model, s.ug, 0) ** 2
            pz = gas_viscosity(model, params, face_average(s.nu, 1)) * strain(model, s.ug, 1) ** 2
            heat = face_average(pr, 0)[:, 1:-1] + face_average(pz, 1)[1:-1]
            diss_gas = jnp.sum(heat * vol)
        else:
            tau = parts["tau"]
            F_w = F_w + jnp.stack([-tau[0], tau[-1]])
            pr = gas_viscosity(model, params, face_average(s.nu)) * strain(model, s.ug) ** 2
            diss_gas = jnp.sum(face_average(pr) * vol)
        drag_heat = src["beta"] * (s.ug - s.u) ** 2
        if "psi" in src:
            drag_heat = drag_heat - src["psi"]
        diss_drag = integrate(drag_heat)
    F_w_mean = jnp.mean(F_w, axis=1) if model.nz else F_w
    torque = (r_w**2 if ann else jnp.ones(2)) * F_w_mean
    u_in, u_out = wall_speeds(params)
    power_bumps = jnp.sum(we_w * F_w_mean * jnp.stack([u_in, u_out]))
    diss_c = integrate(src["gamma_c"])
    diss_v = integrate(src["phi_v"]) if "phi_v" in src else jnp.asarray(0.0)
    diss_w = jnp.sum(we_w * D_w)
    out = {}
    if model.nz:
        side = parts["side"]
        F_sw = -side["S"][:, 1:-1]  # (2, nr): side walls, solids
        if ef.gas_momentum:
            F_sw = F_sw + jnp.stack([-parts["tau_z"][:, 0], parts["tau_z"][:, -1]])[:, 1:-1]
        wm_c = rc**2 if ann else jnp.ones_like(rc)
        torque_side = jnp.sum((wm_c * dr) / model.depth * (F_sw[0] + F_sw[1]))
        power_side = jnp.sum((we_c * dr / model.depth) * (F_sw[0] + F_sw[1])) \
            * side_speed(params)
        diss_sw = jnp.sum((we_c * dr / model.depth) * (side["D"][0] + side["D"][1])[1:-1])
        scale_t = jnp.maximum(jnp.maximum(jnp.abs(torque[0]), jnp.abs(torque[1])),
                              jnp.abs(torque_side))
        out = dict(power_side_walls=power_side, dissipation_side_walls=diss_sw)
    else:
        torque_side = power_side = diss_sw = jnp.asarray(0.0)
        scale_t = jnp.maximum(jnp.abs(torque[0]), jnp.abs(torque[1]))
    power_in = power_bumps + power_side
    total = diss_c + diss_v + diss_gas + diss_drag + diss_w + diss_sw
    res = dict(
        torque_inner=torque[0],
        torque_outer=torque[1],
        torque_side_walls=torque_side,
        torque_imbalance_rel=jnp.abs(torque[0] + torque[1] + torque_side) / scale_t,
        power_in=power_in,
        dissipation_collisional=diss_c,
        dissipation_viscous=diss_v,
        dissipation_gas=diss_gas,
        dissipation_drag=diss_drag,
        dissipation_walls=diss_w,
        power_imbalance_rel=jnp.abs(power_in - total) / jnp.abs(power_in),
    )
    if model.nz:
        res = dict(res, **out)
        order = ["torque_inner", "torque_outer", "torque_side_walls", "torque_imbalance_rel",
                 "power_in", "power_side_walls", "dissipation_collisional",
                 "dissipation_viscous", "dissipation_gas", "dissipation_drag",
                 "dissipation_walls", "dissipation_side_walls", "power_imbalance_rel"]
        res = {k: res[k] for k in order}
    return res
