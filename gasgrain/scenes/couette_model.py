"""The Couette-cell model: differentiable parameters and static structure.

:class:`CouetteParams` is a pytree of every number gradients may flow to (P1 cell; names as the
scene keys). :class:`CouetteModel` holds what is static: the grid, the closure choices, the
effects that are on, and the layout of the unknowns. Building the residual from a model traces
only the terms of the effects that are on.

Dimensionless units (PHYSICS.md §1): lengths by d, velocities by the relative boundary speed
dU, granular temperature by dU**2, stresses by rho_s dU**2. With W the distance between the
bump-centre planes and St = tau_s dU / W (the cell Stokes number, PHYSICS.md §1 [?]), the
dimensionless relaxation time is tau_s* = St W, the gas viscosity mu_g* = 1/(18 St W), and the
drag coefficient beta* = nu (1 - nu)**2 R_drag / (St W) (PHYSICS.md §4.2).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..closures import KineticTheory
from ..geometry import RadialGrid, make_radial_grid
from ..walls import bump_contact_angle


class CouetteParams(eqx.Module):
    """Differentiable parameters of the Couette cell (all dimensionless, scalars)."""

    e: jnp.ndarray  # sphere-sphere normal restitution
    mu_f: jnp.ndarray  # sphere-sphere Coulomb friction (enters through e_eff)
    e_w: jnp.ndarray  # sphere-bump normal restitution
    mu_w: jnp.ndarray  # sphere-bump friction
    beta0_w: jnp.ndarray  # sphere-bump tangential restitution
    nu_mean: jnp.ndarray  # mean solid fraction over the cell
    stokes: jnp.ndarray  # St = tau_s dU / W (unused when the scene is dry)
    inner_speed: jnp.ndarray
    outer_speed: jnp.ndarray
    rdiss_scale: jnp.ndarray  # multiplier on Sangani's R_diss
    k1: jnp.ndarray  # (4,) coefficients of k1(nu)
    log_eps_m: jnp.ndarray  # ln of the lubrication cut-off
    beta0: jnp.ndarray  # sphere-sphere tangential restitution (kept for future closures)

    PARAM_NAMES = (
        "e", "mu_f", "e_w", "mu_w", "beta0_w", "nu_mean", "stokes", "inner_speed",
        "outer_speed", "rdiss_scale", "k1", "log_eps_m", "beta0",
    )


@dataclasses.dataclass(frozen=True)
class Effects:
    """Which physical effects the residual contains (static). See PHYSICS.md §4-§6."""

    gas_dissipation: bool = True
    gas_momentum: bool = False
    slip_production: bool = False
    curvature: bool = True
    bump_friction: bool = True
    large_slip: bool = True

    @property
    def dry(self) -> bool:
        return not (self.gas_dissipation or self.gas_momentum)


@dataclasses.dataclass(frozen=True, eq=False)
class CouetteModel:
    """Static structure of a 1D Couette-cell problem (not traced).

    Two models with the same :attr:`key` compile to the same program (compiled solvers are
    cached on it), so sweeping parameters never recompiles.
    """

    grid: RadialGrid
    kt: KineticTheory
    effects: Effects
    theta_b: float  # bump contact half-angle (PHYSICS.md §6.1)
    gas_viscosity_model: str = "pure"  # or "volume_fraction": (1 - nu) mu_g
    tol: float = 1e-10
    max_steps: int = 60
    dtype: str = "float64"

    @property
    def key(self) -> tuple:
        g = self.grid
        return (
            g.kind, tuple(g.faces.tolist()), self.kt, self.effects, self.theta_b,
            self.gas_viscosity_model, self.tol, self.max_steps, self.dtype,
        )

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, CouetteModel) and self.key == other.key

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
        base = ("solids momentum", "fluctuation energy", "radial balance")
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


def params_from_scene(scene) -> CouetteParams:
    """The differentiable parameters of a :class:`gasgrain.scenes.spec.Scene`."""
    f = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    return CouetteParams(
        e=f(scene.material.e),
        mu_f=f(scene.material.mu_f),
        e_w=f(scene.bumps.e),
        mu_w=f(scene.bumps.mu),
        beta0_w=f(scene.bumps.beta0),
        nu_mean=f(scene.flow.nu_mean),
        stokes=f(scene.flow.stokes if math.isfinite(scene.flow.stokes) else 1e300),
        inner_speed=f(scene.flow.inner_speed),
        outer_speed=f(scene.flow.outer_speed),
        rdiss_scale=f(scene.gas.rdiss_scale),
        k1=f(np.asarray(scene.gas.k1, dtype=float)),
        log_eps_m=f(math.log(scene.gas.eps_m)),
        beta0=f(scene.material.beta0),
    )


def model_from_scene(scene) -> CouetteModel:
    """The static :class:`CouetteModel` of a scene (grid, closures, effects)."""
    g = scene.geometry
    if g.kind == "annulus":
        grid = make_radial_grid("annulus", g.r_inner, g.r_outer, g.cells, g.stretch)
    else:
        grid = make_radial_grid("planar", 0.0, g.gap, g.cells, g.stretch)
    ef = scene.effects
    dry = not math.isfinite(scene.flow.stokes)
    effects = Effects(
        gas_dissipation=bool(ef.gas_dissipation) and not dry,
        gas_momentum=bool(ef.gas_momentum) and not dry,
        slip_production=bool(ef.slip_production) and bool(ef.gas_momentum) and not dry,
        curvature=bool(ef.curvature) and g.kind == "annulus",
        bump_friction=bool(ef.bump_friction),
        large_slip=bool(ef.large_slip),
    )
    kt = KineticTheory(
        radial=scene.material.g0,
        transport=scene.material.closures,
        dissipation=scene.material.dissipation,
        friction=scene.material.friction_model,
    )
    theta_b = float(bump_contact_angle(scene.bumps.diameter, scene.bumps.gap, 1.0))
    return CouetteModel(
        grid=grid,
        kt=kt,
        effects=effects,
        theta_b=theta_b,
        gas_viscosity_model=scene.gas.viscosity_model,
        tol=float(scene.numerics.tol),
        max_steps=int(scene.numerics.max_steps),
        dtype=scene.numerics.precision,
    )
