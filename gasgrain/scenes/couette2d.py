"""Solving the 2D (r, z) microgravity Couette cell with flat frictional side walls.

Entry points (mirroring :mod:`couette` for the 1D cell):

- :func:`solve_couette2d` — damped Newton (pseudo-transient continuation) on the residual of
  :mod:`couette2d_residual`; returns the solver record.
- :func:`steady_state` — converged ``(Y, z)`` as a differentiable function of
  :class:`Couette2DParams` (implicit differentiation: jvp, grad, vmap).
- :func:`observables` — 2D fields and depth-averaged profile.
- :func:`solve_scene_2d` — scene in, :class:`~gasgrain.scenes.couette.CouetteResult` out
  (``gasgrain solve`` calls it when ``geometry.dimensions == 2``).

Default guess. The 1D radial cell of the same scene (same radial grid and closures, no side
walls) is solved first — it costs a few per cent of one 2D solve — and extended uniformly in z;
the 2D Newton then starts as plain Newton (large pseudo time step) and only has to build the
side-wall layers (about 6 steps at the Fig. 2 conditions instead of about 20 from the shear
estimate). If the 1D solve or that start fails, the cold start from the shear estimate with
pseudo-transient continuation is used.

Linear algebra: Newton–Krylov. Each radial column (all z cells and ``ln p``) is one block of
``M = m (nz+2) + 1`` unknowns, so the Jacobian is bordered block-tridiagonal across r with
sparse z-blocks. Its product with a vector is a JVP of the residual (matrix free); GMRES is
right-preconditioned by the exact block-tridiagonal factorisation across r of the (dense)
z-blocks at an earlier iterate, refreshed only when GMRES needs more than a few iterations or
Newton stalls (:mod:`gasgrain.solver.newton`, ``linear_solver="krylov"``). An assembly costs
``3 (3 m + 1)`` coloured JVPs plus 3 VJPs whatever the grid
(:meth:`Couette2DModel.jacobian_pattern`) and ``O(nr M**3)`` flops to factorise. The implicit
derivatives use one exact factorisation at the root (and its transpose for reverse mode).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from .. import solver as _solver
from . import couette as _couette1d
from .couette import (
    PTC_DT0,
    PTC_DT0_WARM,
    CouetteResult,
    _ok,
    _validity_warnings,
    build_solver,
    solver_settings,
)
from .couette2d_balances import balances
from .couette2d_model import (
    Couette2DModel, Couette2DParams, model2d_from_scene, params2d_from_scene,
)
from .couette2d_residual import initial_guess, make_residual, ptc_mask, residual_parts


__all__ = [
    "solve_couette2d", "solve_robust_2d", "steady_state", "steady_state_with_info",
    "observables", "solve_scene_2d", "continuation_2d", "plot_fields",
]


def _solver_kwargs(model: Couette2DModel):
    b = model.base
    kw = solver_settings(b.tol, b.max_steps, max(b.grid.n, model.nz), ptc_mask(model))
    return dict(kw, linear_solver="krylov", pattern=model.jacobian_pattern())


@functools.lru_cache(maxsize=16)
def _compiled(model: Couette2DModel):
    """Jitted residual, solver and guess of one 2D model structure (params traced)."""
    return build_solver(
        make_residual(model), lambda params: initial_guess(model, params), _solver_kwargs(model)
    )


def solve_couette2d(model: Couette2DModel, params: Couette2DParams, Y0=None, z0=None):
    """Newton–Krylov from the default guess (the 1D steady profile extended in z; module
    docstring), or from a converged neighbour ``Y0, z0`` (warm start, essentially plain
    Newton). Returns the 2D solver record; :func:`solve_couette2d_with_guess` also says which
    guess was used."""
    return solve_couette2d_with_guess(model, params, Y0, z0)[0]


def solve_couette2d_with_guess(model: Couette2DModel, params: Couette2DParams, Y0=None,
                               z0=None):
    """``(solution, guess_info)``: :func:`solve_couette2d` and a dict ``guess`` ("given",
    "1d", "shear") with ``newton_iterations_1d`` for the 1D guess."""
    fn, run, guess = _compiled(model)
    if Y0 is not None:
        return run(params, Y0, z0, jnp.asarray(PTC_DT0_WARM)), dict(guess="given")
    sol1 = _couette1d.solve_couette(model.base, params.base)
    info = dict(guess="1d", newton_iterations_1d=int(sol1.steps))
    if _ok(sol1):
        Y0, z0 = _from_1d(model, params, sol1.Y, sol1.z)
        sol = run(params, Y0, z0, jnp.asarray(PTC_DT0_WARM))
        if _ok(sol):
            return sol, info
        info["warm_start_failed"] = True
    Y0, z0 = guess(params)
    return run(params, Y0, z0, jnp.asarray(PTC_DT0)), dict(info, guess="shear")


@functools.partial(jax.jit, static_argnums=0)
def _from_1d(model, params, Y1, z1):
    return initial_guess(model, params, Y1, z1)


def solve_robust_2d(model: Couette2DModel, params: Couette2DParams, n_steps=8,
                    with_info=False):
    """:func:`solve_couette2d`; if it fails and the cell has gas, continuation in St from the
    nearly dry cell (St = 1e4) to the target. Returns ``(solution, stokes_path)`` (plus the
    guess record of :func:`solve_couette2d_with_guess` if ``with_info``)."""
    import equinox as eqx

    sol, info = solve_couette2d_with_guess(model, params)
    ef = model.base.effects
    if _ok(sol) or ef.dry or float(params.base.stokes) >= 1e4:
        return (sol, [], info) if with_info else (sol, [])
    path, Y, z = [], None, None
    for St in np.geomspace(1e4, float(params.base.stokes), n_steps):
        p = eqx.tree_at(lambda q: q.base.stokes, params, jnp.asarray(St, jnp.float64))
        sol = solve_couette2d(model, p, Y, z)
        path.append(float(St))
        if not _ok(sol):
            break
        Y, z = sol.Y, sol.z
    return (sol, path, info) if with_info else (sol, path)


def steady_state_with_info(model: Couette2DModel, params: Couette2DParams, Y0=None, z0=None):
    """``((Y, z), info)``, differentiable in ``params`` by the implicit function theorem
    (jittable: the default guess is the 1D profile when the 1D solve converged, else the shear
    estimate with a cold pseudo-time start, chosen by ``jnp.where``)."""
    fn = make_residual(model)
    kw = _solver_kwargs(model)
    if Y0 is None:
        p0 = jax.lax.stop_gradient(params)
        (Y1, z1), info1 = _couette1d.steady_state_with_info(model.base, p0.base)
        ok1 = (info1.result == _solver.RESULTS.successful) & jnp.all(jnp.isfinite(Y1))
        Ya, za = initial_guess(model, p0, Y1, z1)
        Yb, zb = initial_guess(model, p0)
        Y0, z0 = jnp.where(ok1, Ya, Yb), jnp.where(ok1, za, zb)
        kw["ptc_dt0"] = jnp.where(ok1, PTC_DT0_WARM, PTC_DT0)
    else:
        kw["ptc_dt0"] = PTC_DT0_WARM
    return _solver.steady_state(fn, Y0, z0, params, **kw)


def steady_state(model: Couette2DModel, params: Couette2DParams, Y0=None, z0=None):
    """Converged ``(Y, z)`` of the 2D cell as a differentiable function of ``params``."""
    return steady_state_with_info(model, params, Y0, z0)[0]


def observables(model: Couette2DModel, params: Couette2DParams, Y, z) -> dict:
    """2D fields on the interior cells (``(nr, nz)``, units of d and dU) with coordinates, and
    their depth averages under ``"profile"`` (1D column names; ``sqrtT_over_dU`` is the depth
    average of sqrt(T), the quantity of P1 Fig. 2)."""
    s = residual_parts(Y, z[0], params, model)["state"]
    I = (slice(1, -1), slice(1, -1))  # noqa: E741
    f = {
        "r_over_d": jnp.asarray(model.base.grid.centres[1:-1]),
        "z_over_d": jnp.asarray(model.z_centres[1:-1]),
        "nu": s.nu[I],
        "T_over_dU2": s.T[I],
        "sqrtT_over_dU": jnp.sqrt(s.T[I]),
        "us_over_dU": s.u[I],
    }
    if model.base.effects.gas_momentum:
        f["ug_over_dU"] = s.ug[I]
    prof = {"r_over_d": f["r_over_d"]}
    for k, v in f.items():
        if k not in ("r_over_d", "z_over_d"):
            prof[k] = jnp.mean(v, axis=1)  # uniform dz
    f["profile"] = prof
    return f


def _failure_report(model, params, sol, fn) -> dict:
    F_loc, F_glob = fn(sol.Y, sol.z, params)
    F = np.abs(np.asarray(F_loc))
    F = np.where(np.isfinite(F), F, np.inf)
    i, k = np.unravel_index(int(np.argmax(F)), F.shape)
    nz2 = model.nz + 2
    if k == F.shape[1] - 1:
        eq, j = "radial balance", None
    else:
        eq, j = model.equations[k // nz2], int(k % nz2)
    hist = [float(h) for h in np.asarray(sol.residual_history) if np.isfinite(h)]
    return dict(
        residual_history=hist,
        dominant_equation=eq,
        dominant_cell=[int(i), j],
        dominant_location_r_over_d=float(model.base.grid.centres[i]),
        dominant_location_z_over_d=None if j is None else float(model.z_centres[j]),
        dominant_is_wall=bool(i in (0, model.nr + 1) or j in (0, nz2 - 1)),
        global_constraint_residual=float(np.abs(np.asarray(F_glob)).max()),
        result=_solver.RESULTS[sol.result] or "successful",
        suggestions=[
            "raise numerics.max_steps",
            "refine geometry.cells / geometry.cells_z",
            "continue from a nearby converged scene (larger flow.stokes, nu_mean nearer 0.3)",
        ],
    )


def solve_scene_2d(scene, progress: bool = False) -> CouetteResult:
    """Solve a 2D Couette scene (``geometry.dimensions = 2``); outputs as
    :func:`gasgrain.scenes.couette.solve_scene`, plus ``.fields`` (2D arrays and coordinates
    for ``fields.npz``). ``progress`` is accepted for interface compatibility."""
    model, params = model2d_from_scene(scene), params2d_from_scene(scene)
    fn, run, guess = _compiled(model)
    t0 = time.perf_counter()
    Y0, z0 = guess(params)
    run.lower(params, Y0, z0, jnp.asarray(PTC_DT0)).compile()
    _, run1, guess1 = _couette1d._compiled(model.base)
    Y1, z1 = guess1(params.base)
    run1.lower(params.base, Y1, z1, jnp.asarray(PTC_DT0)).compile()
    _from_1d(model, params, Y1, z1)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol, path, guess_info = solve_robust_2d(model, params, with_info=True)
    jax.block_until_ready(sol.Y)
    solve_s = time.perf_counter() - t0
    converged = _ok(sol)
    g = model.base.grid
    St = float(scene.flow.stokes)
    summary = dict(
        scene=getattr(scene, "name", "scene"),
        converged=converged,
        dimensions=2,
        newton_iterations=int(sol.steps),
        gmres_iterations_total=int(sol.linear_iterations),
        preconditioner_refreshes=int(sol.jacobian_refreshes),
        initial_guess=guess_info,
        linear_solver=("Newton-Krylov: GMRES right-preconditioned by the lagged exact"
                       " block-tridiagonal factorisation across r of dense z-blocks"),
        residual_norm=float(sol.residual_norm),
        stokes=St if math.isfinite(St) else "inf",
        stokes_definition="St = tau_s dU / W, W = distance between bump-centre planes",
        gap_over_radius=g.gap / (0.5 * (g.r_inner + g.r_outer)) if g.kind == "annulus" else 0.0,
        cells=g.n,
        cells_z=model.nz,
        depth=model.depth,
        side_wall_model=model.side_model,
        effects=dataclasses.asdict(model.base.effects),
        stokes_continuation=path,
        timing=dict(compile_s=compile_s, solve_s=solve_s),
    )
    if not converged:
        summary["warnings"] = []
        return CouetteResult(converged=False, profile={}, summary=summary,
                             failure=_failure_report(model, params, sol, fn))
    obs = observables(model, params, sol.Y, sol.z)
    prof = {k: np.asarray(v) for k, v in obs.pop("profile").items()}
    fields = {k: np.asarray(v) for k, v in obs.items()}
    parts = residual_parts(sol.Y, sol.z[0], params, model)
    wall, side = parts["wall"], parts["side"]
    wall_1d = {k: np.asarray(wall[k])[:, 1:-1].ravel() for k in ("v", "T_w")}
    summary["warnings"] = _validity_warnings(model.base, params.base, prof, wall_1d)
    if model.base.effects.gas_dissipation and fields["nu"].max() > 0.45 >= prof["nu"].max():
        summary["warnings"].append(
            f"nu reaches {fields['nu'].max():.3f} locally: Sangani's k1 fit is untested above"
            " ~0.45")
    summary["balances"] = {k: float(v) for k, v in balances(sol.Y, sol.z, params, model).items()}
    v = np.asarray(wall["v"])[:, 1:-1]
    summary["wall_slip_over_dU"] = dict(inner=float(v[0].mean()), outer=float(v[1].mean()))
    vs = np.asarray(side["v"])[:, 1:-1]
    summary["side_wall_slip_over_dU"] = dict(bottom_max=float(np.abs(vs[0]).max()),
                                             top_max=float(np.abs(vs[1]).max()))
    if model.base.effects.gas_momentum:
        d = np.abs(fields["ug_over_dU"] - fields["us_over_dU"])
        summary["max_gas_solid_slip_over_dU"] = float(d.max())
    return CouetteResult(converged=True, profile=prof, summary=summary, fields=fields,
                         Y=sol.Y, z=sol.z)


def continuation_2d(scene, key: str, values, progress: bool = True):
    """Solve the 2D ``scene`` for each value of the dotted ``key`` (e.g. ``"flow.stokes"``,
    the Fig. 2 study), warm-starting each Newton solve from the previous converged state
    (cold start, then St continuation, if a warm start fails). Returns a list of
    :class:`CouetteResult` with ``.profile`` (depth averages) and ``.fields``; a key that
    changes the model structure (grid, effects) recompiles."""
    from ..progress import progress_bar
    from .spec import apply_overrides

    results, Y, z = [], None, None
    for v in progress_bar(list(values), desc=f"2D sweep {key}", disable=not progress):
        val = f"{v!r}" if isinstance(v, str) else f"{float(v)!r}"
        sc = apply_overrides(scene, [f"{key}={val}"])
        model, params = model2d_from_scene(sc), params2d_from_scene(sc)
        sol = None
        if Y is not None and Y.shape == (model.nr + 2, model.block_size):
            sol = solve_couette2d(model, params, Y, z)
        if sol is None or not _ok(sol):
            sol, _ = solve_robust_2d(model, params)
        ok = _ok(sol)
        prof, fields = {}, None
        if ok:
            Y, z = sol.Y, sol.z
            obs = observables(model, params, sol.Y, sol.z)
            prof = {k: np.asarray(a) for k, a in obs.pop("profile").items()}
            fields = {k: np.asarray(a) for k, a in obs.items()}
        results.append(CouetteResult(
            converged=ok, profile=prof, fields=fields, Y=sol.Y, z=sol.z,
            summary=dict(value=v, newton_iterations=int(sol.steps),
                         gmres_iterations=int(sol.linear_iterations)),
        ))
    return results


def plot_fields(result: CouetteResult, path) -> None:
    """Save maps of sqrt(T)/dU, nu and u_s/dU over (r/d, z/d) of a converged 2D result
    (the ``fields.png`` of ``gasgrain solve``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = result.fields
    r, z = f["r_over_d"], f["z_over_d"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for ax, (key, label) in zip(axes, (("sqrtT_over_dU", r"$\sqrt{T}/\Delta U$"),
                                       ("nu", r"$\nu$"), ("us_over_dU", r"$u_s/\Delta U$"))):
        im = ax.pcolormesh(r, z, f[key].T, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label=label)
        ax.set_xlabel("r/d")
    axes[0].set_ylabel("z/d")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
