"""Solving the 1D microgravity Couette cell: the user-level entry points.

- :func:`solve_couette` — structured damped Newton on the residual of
  :mod:`couette_residual` (no gradients; returns the solver's record).
- :func:`steady_state` — the converged unknowns as a differentiable function of
  :class:`CouetteParams` (implicit differentiation, forward and reverse mode, vmap).
- :func:`solve_scene` — scene in, :class:`CouetteResult` out (profile columns, summary with
  balances, warnings and timing, or failure diagnostics); used by ``gasgrain solve``.
- :func:`continuation` — warm-started sweep of one parameter with a progress bar.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import solver as _solver
from ..progress import progress_bar
from .couette_balances import balances
from .couette_model import CouetteModel, CouetteParams, model_from_scene, params_from_scene
from .couette_residual import initial_guess, make_residual, ptc_mask, residual_parts, wall_speeds


__all__ = ["CouetteResult", "continuation", "observables", "solve_couette", "solve_scene", "steady_state"]


PTC_DT0 = 0.1  # pseudo time step of a cold start (scaled residual units)
PTC_DT0_WARM = 1e3  # warm starts: essentially Newton, the pseudo-time shift only as a safeguard


def solver_settings(tol: float, max_steps: int, n_cells: int, mask):
    """Newton settings shared by the 1D and 2D cells: scaled max-norm tolerances and
    pseudo-transient continuation (SER), which behaves as plain Newton once the residual has
    fallen (quadratic end game).

    The scaled residual cannot fall below ~3 eps n**2 (round-off of the flux differences
    across ``n_cells``), so the tolerance is floored there: 4e-9 at n = 2048, below 1e-10
    for n < 300.
    """
    tol = max(tol, 1e-15 * n_cells**2)
    return dict(rtol=tol, atol=tol, max_steps=max_steps, ptc_dt0=PTC_DT0, ptc_mask=mask)


def _solver_kwargs(model: CouetteModel):
    return solver_settings(model.tol, model.max_steps, model.grid.n, ptc_mask(model))


def build_solver(fn, guess_fn, kw):
    """``(fn, run, guess)``: jitted solve ``run(params, Y0, z0, dt0)`` (the pseudo time step
    is traced, so cold and warm starts share one executable) and jitted initial guess."""

    @jax.jit
    def run(params, Y0, z0, dt0):
        return _solver.solve_structured(fn, Y0, z0, params, **{**kw, "ptc_dt0": dt0})

    return fn, run, jax.jit(guess_fn)


@functools.lru_cache(maxsize=32)
def _compiled(model: CouetteModel):
    """Jitted residual, solver and initial guess of one model structure (cached on
    :attr:`CouetteModel.key`; parameters and the pseudo time step are traced)."""
    return build_solver(
        make_residual(model), lambda params: initial_guess(model, params), _solver_kwargs(model)
    )


def _ok(sol) -> bool:
    return bool(sol.result == _solver.RESULTS.successful)


def solve_couette(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """Damped Newton (pseudo-transient continuation) from the shear-state guess, or from a
    converged neighbour ``Y0, z0`` (warm start); returns the solver record."""
    fn, run, guess = _compiled(model)
    if Y0 is None:
        Y0, z0 = guess(params)
        return run(params, Y0, z0, jnp.asarray(PTC_DT0))
    return run(params, Y0, z0, jnp.asarray(PTC_DT0_WARM))


def solve_robust(model: CouetteModel, params: CouetteParams, Y0=None, z0=None, n_steps=10):
    """:func:`solve_couette`, and if that fails, continuation in the Stokes number from the
    nearly dry cell (St = 1e4) down to the requested one, warm-starting each solve. Returns
    ``(solution, path)`` where ``path`` lists the Stokes numbers used (empty if direct)."""
    sol = solve_couette(model, params, Y0, z0)
    if _ok(sol) or not (model.effects.gas_dissipation or model.effects.gas_momentum):
        return sol, []
    target = float(params.stokes)
    if target >= 1e4:
        return sol, []
    path, Y, z, last = [], None, None, sol
    for St in np.geomspace(1e4, target, n_steps):
        p = eqx.tree_at(lambda q: q.stokes, params, jnp.asarray(St, params.stokes.dtype))
        last = solve_couette(model, p, Y, z)
        path.append(float(St))
        if not _ok(last):
            return last, path
        Y, z = last.Y, last.z
    return last, path


def steady_state(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """Converged ``(Y, z)`` as a differentiable function of ``params`` (implicit function
    theorem on the same structured factorisation; the Newton loop is never unrolled).

    Forward (``jax.jvp``/``jacfwd``) and reverse (``jax.grad``) mode and ``jax.vmap`` all
    work. Pass a converged neighbour as ``Y0, z0`` for hard cases (see :func:`solve_robust`);
    check convergence with :func:`steady_state_with_info` where it matters.
    """
    return steady_state_with_info(model, params, Y0, z0)[0]


def steady_state_with_info(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """``((Y, z), info)``: :func:`steady_state` plus the (non-differentiable) solver record."""
    fn = make_residual(model)
    kw = _solver_kwargs(model)
    if Y0 is None:
        Y0, z0 = initial_guess(model, jax.lax.stop_gradient(params))
    else:
        kw["ptc_dt0"] = PTC_DT0_WARM
    return _solver.steady_state(fn, Y0, z0, params, **kw)


def observables(model: CouetteModel, params: CouetteParams, Y, z) -> dict:
    """Interior-cell profile columns (dimensionless, units of d and dU) as jnp arrays."""
    parts = residual_parts(Y, z[0], params, model)
    s = parts["state"]
    cols = {
        "r_over_d": jnp.asarray(model.grid.centres[1:-1]),
        "nu": s.nu[1:-1],
        "T_over_dU2": s.T[1:-1],
        "sqrtT_over_dU": jnp.sqrt(s.T[1:-1]),
        "us_over_dU": s.u[1:-1],
    }
    if model.effects.gas_momentum:
        cols["ug_over_dU"] = s.ug[1:-1]
    return cols


@dataclasses.dataclass
class CouetteResult:
    converged: bool
    profile: dict
    summary: dict
    failure: dict | None = None
    fields: dict | None = None
    Y: object = None
    z: object = None


def _validity_warnings(model, params, prof, wall) -> list[str]:
    g = model.grid
    out = []
    if g.kind == "annulus":
        ratio = g.gap / (0.5 * (g.r_inner + g.r_outer))
        if ratio > 1.0 / 15.0:
            out.append(
                f"gap/mean radius = {ratio:.3g} > 1/15: secondary flows are not negligible (P1)"
            )
    nu = np.asarray(prof["nu"])
    if model.effects.gas_dissipation and nu.max() > 0.45:
        out.append(
            f"nu reaches {nu.max():.3f}: Sangani's k1 fit turns negative above 0.471 and is"
            " untested above ~0.45 (PHYSICS.md §4.1)"
        )
    packing = float(model.kt.packing)
    if nu.max() > 0.95 * packing:
        where = float(np.asarray(prof["r_over_d"])[int(np.argmax(nu))])
        hint = (
            "" if model.kt.radial != "carnahan_starling"
            else " (a g0 that diverges at packing, material.g0 = \"torquato\", keeps nu below it)"
        )
        out.append(
            f"nu reaches {nu.max():.3f} at r/d = {where:.2f}, within 5% of random close packing"
            f" ({packing}) or beyond: a dense, nearly jammed layer where kinetic theory is"
            f" stretched{hint}"
        )
    if model.effects.gas_dissipation and float(params.stokes) < 1.0:
        out.append("St < 1: Sangani et al. (1996) assume St >~ 1 (PHYSICS.md §4.1)")
    xi = np.abs(np.asarray(wall["v"]) / np.sqrt(np.asarray(wall["T_w"])))
    if not model.effects.large_slip and xi.max() > 0.5:
        out.append(
            f"slip/sqrt(T) = {xi.max():.2f} at a wall with the small-slip wall model:"
            " turn effects.large_slip on"
        )
    return out


def _failure_report(model, params, sol, fn) -> dict:
    Y, z = sol.Y, sol.z
    F_loc, F_glob = fn(Y, z, params)
    F = np.abs(np.asarray(F_loc))
    F = np.where(np.isfinite(F), F, np.inf)
    i, j = np.unravel_index(int(np.argmax(F)), F.shape)
    r = model.grid.centres[i]
    hist = [float(h) for h in np.asarray(sol.residual_history) if np.isfinite(h)]
    suggestions = [
        "raise numerics.max_steps",
        "refine geometry.cells or cluster cells at the walls (geometry.stretch = 0.5)",
        "continue from a nearby converged scene (e.g. larger flow.stokes or nu_mean closer to 0.3)",
    ]
    if not model.effects.large_slip:
        suggestions.append("turn effects.large_slip on")
    nu = np.asarray(residual_parts(Y, z[0], params, model)["state"].nu)
    packing = float(model.kt.packing)
    if np.nanmax(nu) > 0.99 * packing:
        where = float(model.grid.centres[int(np.nanargmax(nu))])
        suggestions.insert(
            0,
            f"the cell jams near r/d = {where:.2f} (nu -> {np.nanmax(nu):.3f}, packing {packing}):"
            " kinetic theory has no steady collisional state there; raise flow.stokes, lower"
            " flow.nu_mean or make the walls less dissipative",
        )
    return dict(
        residual_history=hist,
        dominant_equation=model.equations[j],
        dominant_cell=int(i),
        dominant_location_r_over_d=float(r),
        dominant_is_wall=bool(i in (0, model.grid.n + 1)),
        global_constraint_residual=float(np.abs(np.asarray(F_glob)).max()),
        result=_solver.RESULTS[sol.result] or "successful",
        suggestions=suggestions,
    )


def solve_scene(scene, progress: bool = False) -> CouetteResult:
    """Solve a 1D Couette scene; see :class:`CouetteResult` and the README for outputs."""
    if getattr(scene.geometry, "dimensions", 1) == 2:
        from .couette2d import solve_scene_2d

        return solve_scene_2d(scene, progress=progress)
    if scene.numerics.precision != "float64":
        raise NotImplementedError(
            "numerics.precision = float32 is available only in the benchmarks so far"
            " (steady solves run in float64)"
        )
    model = model_from_scene(scene)
    params = params_from_scene(scene)
    fn, run, guess = _compiled(model)
    t0 = time.perf_counter()
    Y0, z0 = guess(params)
    dt0 = jnp.asarray(PTC_DT0)
    run.lower(params, Y0, z0, dt0).compile()  # the same executable serves the solve below
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol, path = solve_robust(model, params)
    jax.block_until_ready(sol.Y)
    solve_s = time.perf_counter() - t0
    converged = _ok(sol)
    St = float(scene.flow.stokes)
    summary = dict(
        scene=getattr(scene, "name", "scene"),
        converged=converged,
        newton_iterations=int(sol.steps),
        residual_norm=float(sol.residual_norm),
        stokes=St if math.isfinite(St) else "inf",
        stokes_definition="St = tau_s dU / W, W = distance between bump-centre planes",
        gap_over_radius=(
            model.grid.gap / (0.5 * (model.grid.r_inner + model.grid.r_outer))
            if model.grid.kind == "annulus"
            else 0.0
        ),
        cells=model.grid.n,
        effects=dataclasses.asdict(model.effects),
        stokes_continuation=path,
        timing=dict(compile_s=compile_s, solve_s=solve_s),
    )
    if not converged:
        summary["warnings"] = []
        return CouetteResult(
            converged=False, profile={}, summary=summary,
            failure=_failure_report(model, params, sol, fn),
        )
    prof = {k: np.asarray(v) for k, v in observables(model, params, sol.Y, sol.z).items()}
    parts = residual_parts(sol.Y, sol.z[0], params, model)
    wall = parts["wall"]
    summary["warnings"] = _validity_warnings(model, params, prof, wall)
    summary["balances"] = {k: float(v) for k, v in balances(sol.Y, sol.z, params, model).items()}
    u_in, u_out = wall_speeds(params)
    summary["wall_slip_over_dU"] = dict(inner=float(wall["v"][0]), outer=float(wall["v"][1]))
    if model.effects.gas_momentum:
        d = np.abs(prof["ug_over_dU"] - prof["us_over_dU"])
        summary["max_gas_solid_slip_over_dU"] = float(d.max())
    return CouetteResult(converged=True, profile=prof, summary=summary, Y=sol.Y, z=sol.z)


def continuation(scene, key: str, values, progress: bool = True):
    """Solve ``scene`` for each value of the dotted ``key`` (e.g. ``"flow.stokes"``),
    warm-starting each Newton solve from the previous converged state. Returns a list of
    :class:`CouetteResult` (one per value, in order)."""
    from .spec import apply_overrides

    results = []
    Y = z = None
    for v in progress_bar(list(values), desc=f"sweep {key}", disable=not progress):
        sc = apply_overrides(scene, [f"{key}={v!r}" if isinstance(v, str) else f"{key}={float(v)!r}"])
        model, params = model_from_scene(sc), params_from_scene(sc)
        warm = Y is not None and Y.shape == (model.grid.n + 2, model.n_fields)
        sol = solve_couette(model, params, Y, z) if warm else solve_couette(model, params)
        if not _ok(sol):
            sol, _ = solve_robust(model, params)
        ok = _ok(sol)
        if ok:
            Y, z = sol.Y, sol.z
            prof = {k: np.asarray(v) for k, v in observables(model, params, sol.Y, sol.z).items()}
        else:
            prof = {}
        results.append(CouetteResult(converged=ok, profile=prof, summary=dict(value=v, newton_iterations=int(sol.steps)), Y=sol.Y, z=sol.z))
    return results
