r"""Solving the Couette cell, 1D or 2D: the user-level entry points.

- :func:`solve_couette` -- damped Newton (pseudo-transient continuation) on the residual of
  :mod:`.residual1d` / :mod:`.residual2d`; returns the solver record (no gradients).
- :func:`solve_robust` -- the same, and if it fails, continuation in the Stokes number from
  the nearly dry cell (St = 1e4) down to the requested one.
- :func:`steady_state` -- the converged unknowns as a differentiable function of
  :class:`~.model.CouetteParams` (implicit differentiation, forward and reverse mode, vmap).
- :func:`observables`, :func:`profile` -- the profile columns (2D: fields and depth averages).
- :func:`solve_scene` -- scene in, :class:`CouetteResult` out (profile columns, summary with
  balances, the validity block and its warnings, and timing, or failure diagnostics); used
  by ``gasgrain solve``; ``initial=`` starts it from a converged state (``--start-from``).
- :func:`continuation` -- warm-started sweep of one scene key with a progress bar.

Linear algebra. 1D: the exact bordered block-tridiagonal Newton of :mod:`gasgrain.solver`.
2D: Newton-Krylov -- each radial column (all z cells and ``ln p``) is one block of
``M = m (nz+2) + 1`` unknowns; the Jacobian-vector product is a JVP of the residual; GMRES is
right-preconditioned by the exact block-tridiagonal factorisation across r of the (dense)
z-blocks at an earlier iterate, refreshed only when GMRES needs more than a few iterations or
Newton stalls. An assembly costs ``3 (3 m + 1)`` coloured JVPs plus 3 VJPs whatever the grid
(:meth:`CouetteModel.jacobian_pattern`). The implicit derivatives use one exact factorisation
at the root (and its transpose for reverse mode), shared by all tangents.

Default 2D guess. The 1D radial cell of the same scene is solved first -- a few per cent of
one 2D solve -- and extended uniformly in z; the 2D Newton then starts as plain Newton (large
pseudo time step) and only has to build the side-wall layers. If the 1D solve or that start
fails, the cold start from the shear estimate with pseudo-transient continuation is used.

Precision: the solves run in float64. They check that JAX has float64 enabled and raise
:class:`gasgrain.Float64Required` naming :func:`gasgrain.enable_float64` otherwise (``import
gasgrain`` leaves the global JAX configuration alone); only a model built from a scene with
``numerics.precision = "float32"`` runs in float32 (the benchmarks' work-precision runs).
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

from ... import solver as _solver
from ..._precision import require_float64
from ...progress import progress_bar
from . import residual1d, residual2d
from .audit import balances
from .diagnostics import failure_report
from .model import CouetteModel, CouetteParams
from .parameters import model_from_scene, params_from_scene
from .terms import CellState


__all__ = [
    "CouetteResult", "PTC_DT0", "PTC_DT0_WARM", "continuation", "observables", "profile",
    "solve_couette", "solve_couette_with_guess", "solve_robust", "solve_scene",
    "steady_state", "steady_state_with_info", "root_state", "residual_module", "make_residual",
    "initial_guess", "residual_parts", "solver_settings", "plot_fields",
]


PTC_DT0 = 0.1  # pseudo time step of a cold start (scaled residual units)
PTC_DT0_FAST = 1.0  # 1D cold starts try this first, then PTC_DT0
# ... for at most this many steps. Where the bold start helps (the dilute cells, where the
# cautious one fails) it converges in 10-28 steps (nu_mean 0.05 ... 0.005, St 10 ... inf, 64
# and 256 cells); where it fails it fails within 11 steps or stalls to the step limit (the
# Fig. 2 cell at 64 cells: 60 steps, 3x the cautious solve that follows)
FAST_STEP_LIMIT = 40
PTC_DT0_WARM = 1e3  # warm starts: essentially Newton, the pseudo-time shift only as a safeguard
STOKES_CONTINUATION_START = 1e4  # nearly dry cell where robust solves start


def _check_precision(model: CouetteModel) -> None:
    """float64 models need JAX's float64 (float32 runs only where a scene asks for it)."""
    if model.dtype == "float64":
        require_float64()


def residual_module(model: CouetteModel):
    """:mod:`.residual2d` for a model with a depth grid, else :mod:`.residual1d`."""
    return residual2d if model.nz else residual1d


def make_residual(model: CouetteModel):
    """Scaled residual ``fn(Y, z, params) -> (F_loc, F_glob)`` of the model's dimension."""
    return residual_module(model).make_residual(model)


def initial_guess(model: CouetteModel, params: CouetteParams):
    """Shear-estimate guess ``(Y0, z0)`` (2D: the 1D guess extended in z)."""
    return residual_module(model).initial_guess(model, params)


def residual_parts(Y, Lam, params: CouetteParams, model: CouetteModel) -> dict:
    """All residual pieces of the model's dimension (for balances and diagnostics)."""
    return residual_module(model).residual_parts(Y, Lam, params, model)


def solver_settings(tol, max_steps: int, n_cells: int, mask):
    """Newton settings: scaled max-norm tolerances and pseudo-transient continuation (SER),
    which behaves as plain Newton once the residual has fallen (quadratic end game).

    The scaled residual cannot fall below ~3 eps n**2 (round-off of the flux differences
    across ``n_cells``), so the tolerance is floored there: 4e-9 at n = 2048, below 1e-10
    for n < 300. ``tol`` may be a traced value (the driver's compiled solver takes it as an
    argument, so changing ``numerics.tol`` compiles nothing new).
    """
    floor = 1e-15 * n_cells**2
    tol = max(tol, floor) if isinstance(tol, (int, float)) else jnp.maximum(tol, floor)
    return dict(rtol=tol, atol=tol, max_steps=max_steps, ptc_dt0=PTC_DT0, ptc_mask=mask)


def _solver_kwargs(model: CouetteModel, tol=None):
    res = residual_module(model)
    kw = solver_settings(model.tol if tol is None else tol, model.max_steps,
                         max(model.grid.n, model.nz), res.ptc_mask(model))
    if model.nz:
        kw.update(linear_solver="krylov", pattern=model.jacobian_pattern())
    return kw


def _residual(model: CouetteModel):
    """The model's residual function, built once per model structure (held by its
    :class:`_Programs`): every trace of it (steady states, implicit derivatives, diagnostics)
    reuses one Python function, so the nested jits inside the solver find their traces again."""
    return _programs(model).fn


_SOLUTION_FIELDS = ("Y", "z", "result", "steps", "residual_norm", "residual_history",
                    "linear_iterations", "jacobian_refreshes")


def _solution_record(sol) -> dict:
    return {k: (jax.tree.leaves(sol.result)[0] if k == "result" else getattr(sol, k))
            for k in _SOLUTION_FIELDS}


def _solution(d: dict):
    """The :class:`gasgrain.solver.NewtonSolution` of a record of the compiled solver
    (without the Jacobian at the root, which the driver's callers do not use)."""
    result = jax.tree.unflatten(jax.tree.structure(_solver.RESULTS.successful), [d["result"]])
    return _solver.NewtonSolution(
        Y=d["Y"], z=d["z"], result=result, steps=d["steps"], residual_norm=d["residual_norm"],
        residual_history=d["residual_history"], linear_iterations=d["linear_iterations"],
        jacobian_refreshes=d["jacobian_refreshes"], jacobian=None)


class _Programs:
    """The compiled programs of one model structure (:attr:`CouetteModel.structure_key`),
    each a :class:`gasgrain.executables.Program`: traced and compiled once per process, and
    kept on disk when the compilation cache is on, so a later run neither traces nor compiles
    them. Every run-time value is an argument: parameters, initial state, pseudo time step
    and tolerance.

    - ``newton(params, Y0, z0, dt0, tol, limit)``: the damped Newton / Newton-Krylov solve
      (``limit``: the most steps, at most ``model.max_steps``);
    - ``guess(params)``: the shear-estimate initial guess;
    - ``from_1d(params, Y1, z1)`` (2D): the 1D profile extended in z;
    - ``post(params, Y, z)``: everything :func:`solve_scene` and :func:`continuation` read
      from a converged state (profile columns, wall slip and temperature, balances) in one
      program instead of some hundred small eager ones.
    """

    def __init__(self, model: CouetteModel):
        from ...executables import Program

        fn = make_residual(model)
        key = model.structure_key

        def newton(params, Y0, z0, dt0, tol, limit):
            kw = {**_solver_kwargs(model, tol), "ptc_dt0": dt0, "step_limit": limit}
            return _solution_record(_solver.solve_structured(fn, Y0, z0, params, **kw))

        def guess(params):
            Y, z = initial_guess(model, params)
            return dict(Y=Y, z=z)

        self.fn = fn
        self.newton = Program("couette.newton", newton, key)
        self.guess = Program("couette.guess", guess, key)
        self.post = Program("couette.post", lambda p, Y, z: _post_record(model, p, Y, z), key)
        if model.nz:
            def from_1d(params, Y1, z1):
                Y, z = residual2d.initial_guess(model, params, Y1, z1)
                return dict(Y=Y, z=z)

            self.from_1d = Program("couette.from_1d", from_1d, key)


_PROGRAMS: dict = {}


def _programs(model: CouetteModel) -> _Programs:
    p = _PROGRAMS.get(model.structure_key)
    if p is None:
        p = _PROGRAMS[model.structure_key] = _Programs(model)
    return p


def _tol(model: CouetteModel):
    return jnp.asarray(model.tol, model.dtype)


def _compiled(model: CouetteModel):
    """``(fn, run, guess)`` of one model structure: the residual, the solve
    ``run(params, Y0, z0, dt0, tol=model.tol, limit=model.max_steps) -> NewtonSolution`` and
    the initial guess ``guess(params) -> (Y0, z0)``, all served by :class:`_Programs`."""
    progs = _programs(model)

    def run(params, Y0, z0, dt0, tol=None, limit=None):
        tol = _tol(model) if tol is None else jnp.asarray(tol, model.dtype)
        limit = jnp.asarray(model.max_steps if limit is None else limit, jnp.int32)
        return _solution(progs.newton(params, Y0, z0, jnp.asarray(dt0, model.dtype), tol,
                                      limit))

    def guess(params):
        d = progs.guess(params)
        return d["Y"], d["z"]

    return progs.fn, run, guess


def _ok(sol) -> bool:
    return bool(sol.result == _solver.RESULTS.successful)


def _from_1d(model, params, Y1, z1):
    d = _programs(model).from_1d(params, Y1, z1)
    return d["Y"], d["z"]


def solve_couette_with_guess(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """``(solution, guess_info)``: :func:`solve_couette` and which guess was used
    (``guess``: "given", "shear" or, in 2D, "1d" with ``newton_iterations_1d``)."""
    _check_precision(model)
    fn, run, guess = _compiled(model)
    if Y0 is not None:
        return run(params, Y0, z0, jnp.asarray(PTC_DT0_WARM)), dict(guess="given")
    info = {}
    if model.nz:
        sol1 = solve_couette(model.radial(), params)
        info = dict(guess="1d", newton_iterations_1d=int(sol1.steps))
        if _ok(sol1):
            Y1, z1 = _from_1d(model, params, sol1.Y, sol1.z)
            sol = run(params, Y1, z1, jnp.asarray(PTC_DT0_WARM))
            if _ok(sol):
                return sol, info
            info["warm_start_failed"] = True
    Y0, z0 = guess(params)
    if not model.nz:
        # a bolder pseudo time step first: the dilute cells (nu_mean <~ 0.05, slip-dominated)
        # crawl at PTC_DT0 (54 of 60 steps at nu_mean = 0.02, 13 at PTC_DT0_FAST); the
        # cautious start stays the fallback (one more 1D solve, a few ms); the bold one gives
        # up after FAST_STEP_LIMIT steps
        sol = run(params, Y0, z0, jnp.asarray(PTC_DT0_FAST), limit=FAST_STEP_LIMIT)
        if _ok(sol):
            return sol, dict(info, guess="shear")
    return run(params, Y0, z0, jnp.asarray(PTC_DT0)), dict(info, guess="shear")


def solve_couette(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """Damped Newton (pseudo-transient continuation) from the default guess (1D: the
    shear-state guess; 2D: the 1D steady profile extended in z), or from a converged
    neighbour ``Y0, z0`` (warm start, essentially plain Newton); returns the solver record."""
    return solve_couette_with_guess(model, params, Y0, z0)[0]


def solve_robust(model: CouetteModel, params: CouetteParams, Y0=None, z0=None, n_steps=None,
                 with_info=False, max_halvings=4):
    """:func:`solve_couette`, and if that fails in a cell with gas, continuation in the Stokes
    number from the nearly dry cell (St = 1e4) down to the requested one, warm-starting each
    solve; a step that fails is halved in log St (at most ``max_halvings`` times in a row)
    and retried from the last converged state. Returns ``(solution, path)`` with ``path`` the
    Stokes numbers tried (empty if direct), plus, if ``with_info``, the guess record of
    :func:`solve_couette_with_guess` with the continuation under ``"continuation"``
    (``converged``: the Stokes numbers reached, ``failed_at``, ``Y``/``z``: the last converged
    state or None)."""
    n_steps = n_steps or (8 if model.nz else 10)
    sol, info = solve_couette_with_guess(model, params, Y0, z0)
    target = float(params.stokes)
    if _ok(sol) or model.effects.dry or target >= STOKES_CONTINUATION_START:
        return (sol, [], info) if with_info else (sol, [])
    path, reached, Y, z, failed = [], [], None, None, None
    lo, hi = math.log(STOKES_CONTINUATION_START), math.log(target)
    h0 = (hi - lo) / (n_steps - 1)
    cur, h, halvings = lo, 0.0, 0
    while True:
        nxt = max(cur + h, hi) if h else lo  # h < 0: St falls toward the target
        St = target if nxt <= hi else math.exp(nxt)
        p = eqx.tree_at(lambda q: q.stokes, params, jnp.asarray(St, params.stokes.dtype))
        trial = solve_couette(model, p, Y, z)
        path.append(St)
        if _ok(trial):
            sol, Y, z, cur, failed = trial, trial.Y, trial.z, nxt, None
            reached.append(St)
            if nxt <= hi:
                break
            halvings = max(halvings - 1, 0)
            h = h0 / 2**halvings
            continue
        failed = St
        if Y is None or halvings >= max_halvings:
            sol = trial
            break
        halvings += 1
        h = h0 / 2**halvings
    info = dict(info, continuation=dict(converged=reached, failed_at=failed, Y=Y, z=z))
    return (sol, path, info) if with_info else (sol, path)


def steady_state_with_info(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """``((Y, z), info)``: :func:`steady_state` plus the (non-differentiable) solver record.

    Jittable. Without ``Y0`` the 2D cell starts from the 1D steady profile when that 1D solve
    converged, else from the shear estimate with a cold pseudo-time start (``jnp.where``).
    """
    _check_precision(model)
    fn = _residual(model)
    kw = _solver_kwargs(model)
    if Y0 is not None:
        kw["ptc_dt0"] = PTC_DT0_WARM
    elif model.nz:
        p0 = jax.lax.stop_gradient(params)
        (Y1, z1), info1 = steady_state_with_info(model.radial(), p0)
        ok1 = (info1.result == _solver.RESULTS.successful) & jnp.all(jnp.isfinite(Y1))
        Ya, za = residual2d.initial_guess(model, p0, Y1, z1)
        Yb, zb = residual2d.initial_guess(model, p0)
        Y0, z0 = jnp.where(ok1, Ya, Yb), jnp.where(ok1, za, zb)
        kw["ptc_dt0"] = jnp.where(ok1, PTC_DT0_WARM, PTC_DT0)
    else:
        Y0, z0 = initial_guess(model, jax.lax.stop_gradient(params))
    return _solver.steady_state(fn, Y0, z0, params, **kw)


def steady_state(model: CouetteModel, params: CouetteParams, Y0=None, z0=None):
    """Converged ``(Y, z)`` as a differentiable function of ``params`` (implicit function
    theorem on the same structured factorisation; the Newton loop is never unrolled).

    Forward (``jax.jvp``/``jacfwd``) and reverse (``jax.grad``) mode and ``jax.vmap`` all
    work. Pass a converged neighbour as ``Y0, z0`` for hard cases (see :func:`solve_robust`);
    check convergence with :func:`steady_state_with_info` where it matters.
    """
    return steady_state_with_info(model, params, Y0, z0)[0]


def root_state(model: CouetteModel, params: CouetteParams, Y, z):
    """A converged ``(Y, z)`` (e.g. from :func:`solve_couette`) as a differentiable function
    of ``params``: the implicit derivatives of :func:`steady_state` without the Newton loop
    (one Jacobian assembly and factorisation at the root, shared by every tangent)."""
    kw = _solver_kwargs(model)
    return _solver.implicit_root(_residual(model), Y, z, params, kw.get("pattern"))


def _state(model, params, Y, z):
    return residual_parts(Y, z[0], params, model)["state"]


def observables(model: CouetteModel, params: CouetteParams, Y, z) -> dict:
    """Interior-cell columns (dimensionless, units of d and dU) as jnp arrays.

    1D: the profile (``r_over_d``, ``nu``, ``T_over_dU2``, ``sqrtT_over_dU``, ``us_over_dU``
    [, ``ug_over_dU``]). 2D: the fields ``(nr, nz)`` under the same names, with ``r_over_d``,
    ``z_over_d``, and their depth averages under ``"profile"`` (``sqrtT_over_dU`` there is the
    depth average of sqrt(T), the quantity of P1 Fig. 2).
    """
    s = _state(model, params, Y, z)
    I = (slice(1, -1), slice(1, -1)) if model.nz else slice(1, -1)  # noqa: E741
    f = {
        "r_over_d": jnp.asarray(model.grid.centres[1:-1]),
        "nu": s.nu[I],
        "T_over_dU2": s.T[I],
        "sqrtT_over_dU": jnp.sqrt(s.T[I]),
        "us_over_dU": s.u[I],
    }
    if model.effects.gas_momentum:
        f["ug_over_dU"] = s.ug[I]
    if not model.nz:
        return f
    prof = {"r_over_d": f["r_over_d"]}
    for k, v in f.items():
        if k != "r_over_d":
            prof[k] = jnp.mean(v, axis=1)  # uniform dz
    f["z_over_d"] = jnp.asarray(model.z_centres[1:-1])
    f["profile"] = prof
    return f


def profile(model: CouetteModel, params: CouetteParams, Y, z) -> dict:
    """The (depth-averaged, in 2D) profile columns: what the inverse problems observe."""
    obs = observables(model, params, Y, z)
    return obs["profile"] if model.nz else obs


@dataclasses.dataclass
class CouetteResult:
    """A solved (or failed) cell. ``converged`` is the numerical statement (Newton met its
    tolerance); whether the state lies inside the theory is ``validity``
    (:class:`gasgrain.scenes.validity.Validity`; its ``block`` is ``summary["validity"]``,
    None when not converged). A state at the packing limit is a converged solution outside
    the theory: ``validity.packing_reached()`` (the CLI exits 3 on it). Properties of the
    geometry outside the theory are notes, not violations: ``validity.notes``
    (``summary["geometry_notes"]``)."""

    converged: bool
    profile: dict
    summary: dict
    failure: dict | None = None
    fields: dict | None = None
    Y: object = None
    z: object = None
    validity: object = None


def _post_record(model, params, Y, z) -> dict:
    """Flat record of what the scene driver reads from a converged state (one program):
    ``obs.*`` the observables (2D: fields), ``profile.*`` (2D) their depth averages,
    ``wall.v`` / ``wall.T_w`` the bumpy walls' slip and temperature (2D: per interior z
    cell), ``side.v`` (2D) the side walls' slip, ``balance.*`` the torque and power audit
    (:func:`.audit.balances`), ``validity.r_diss`` Sangani's R_diss on the cells and
    ``validity.r_diss_ref`` at the end of its fit (what the validity checks read; here they
    cost no eager JAX operations)."""
    from ...closures import sangani
    from ..validity import RDISS_FIT_NU_MAX

    obs = dict(observables(model, params, Y, z))
    out = {f"profile.{k}": v for k, v in obs.pop("profile", {}).items()}
    out.update({f"obs.{k}": v for k, v in obs.items()})
    parts = residual_parts(Y, z[0], params, model)
    out["wall.v"], out["wall.T_w"] = parts["wall"]["v"], parts["wall"]["T_w"]
    if model.nz:
        out["side.v"] = parts["side"]["v"]
    out.update({f"balance.{k}": v for k, v in balances(Y, z, params, model).items()})

    def r_diss(nu):
        return sangani.r_diss(nu, model.kt.g0(nu), k1_coeffs=params.k1,
                              log_eps_m=params.log_eps_m, rdiss_scale=params.rdiss_scale)

    out["validity.r_diss"] = r_diss(obs["nu"])
    out["validity.r_diss_ref"] = r_diss(jnp.asarray(RDISS_FIT_NU_MAX, obs["nu"].dtype))
    return out


def _post(model, params, Y, z) -> dict:
    """:func:`_post_record` as NumPy arrays, from the model's compiled ``post`` program;
    keys ``profile`` and ``fields`` (2D; None in 1D) hold the column dicts."""
    rec = {k: np.asarray(v) for k, v in _programs(model).post(params, Y, z).items()}
    obs = {k[4:]: v for k, v in rec.items() if k.startswith("obs.")}
    if model.nz:
        prof = {k[8:]: v for k, v in rec.items() if k.startswith("profile.")}
        fields = obs
    else:
        prof, fields = obs, None
    return dict(profile=prof, fields=fields, wall=dict(v=rec["wall.v"], T_w=rec["wall.T_w"]),
                r_diss=dict(r_diss=rec["validity.r_diss"],
                            r_diss_ref=float(rec["validity.r_diss_ref"])),
                side_v=rec.get("side.v"),
                balances={k[8:]: float(v) for k, v in rec.items() if k.startswith("balance.")})


def _validity(scene, model, wall, prof, fields, r_diss=None):
    """The validity block of a converged solution (:func:`gasgrain.scenes.validity.
    assess_scene`), with the bumpy walls' slip / sqrt(T) (per wall cell along z in 2D) and
    ``r_diss`` (``{"r_diss", "r_diss_ref"}`` of :func:`_post`, or None)."""
    from ..validity import assess_scene

    v, T = np.asarray(wall["v"]), np.asarray(wall["T_w"])  # 2D: (2, nz) already
    xi = v / np.sqrt(T)
    return assess_scene(scene, prof, fields, wall_xi={"inner": xi[0], "outer": xi[1]},
                        **(r_diss or {}))


def _precompile(model, params):
    """Compile (or load from the cache) the programs :func:`solve_scene` will call, timed
    apart from the solve."""
    progs = _programs(model)
    g = progs.guess(params)
    dt0 = jnp.asarray(PTC_DT0, model.dtype)
    limit = jnp.asarray(model.max_steps, jnp.int32)
    progs.newton.prepare(params, g["Y"], g["z"], dt0, _tol(model), limit)
    progs.post.prepare(params, g["Y"], g["z"])
    if model.nz:
        radial = model.radial()
        g1 = _programs(radial).guess(params)
        _programs(radial).newton.prepare(params, g1["Y"], g1["z"], dt0, _tol(radial), limit)
        progs.from_1d.prepare(params, g1["Y"], g1["z"])


def _failure(model, params, sol, fn, cont) -> dict:
    """:func:`.diagnostics.failure_report` of a failed :func:`solve_robust`, with its Stokes
    continuation ``cont`` (and the state at the last Stokes number reached)."""
    if cont is not None:
        last = None
        if cont["Y"] is not None:
            p = eqx.tree_at(lambda q: q.stokes, params,
                            jnp.asarray(cont["converged"][-1], params.stokes.dtype))
            last = _state(model, p, cont["Y"], cont["z"])
        cont = dict(converged=cont["converged"], failed_at=cont["failed_at"], last_state=last)
    return failure_report(model, params, sol, fn, _state(model, params, sol.Y, sol.z), cont)


def solve_scene(scene, progress: bool = False, log_validity: bool = False,
                initial=None) -> CouetteResult:
    """Solve a Couette scene (1D, or 2D with ``geometry.dimensions = 2``); see
    :class:`CouetteResult` and the README for outputs (2D adds ``.fields`` for
    ``fields.npz``). ``progress`` is accepted for interface compatibility.

    The validity block of a converged solution is ``result.validity`` (its ``block`` is
    ``summary["validity"]``; ``summary["warnings"]`` one line per violated criterion,
    ``summary["geometry_notes"]`` the notes on the geometry). With ``log_validity=True``
    the warnings go to ``logging.getLogger("gasgrain")`` at WARNING and the notes at INFO
    (:func:`gasgrain.scenes.validity.log_validity`), each prefixed with the scene name;
    off by default, so a caller that reports the block itself (the CLI) prints nothing
    twice.

    ``initial``: a converged state of the same model structure to start from (a
    :class:`CouetteResult`, a ``(Y, z)`` pair, or a :class:`.warmstart.SavedState`, e.g. an
    earlier run's ``state.npz``): Newton starts there (:func:`solve_couette` with ``Y0, z0``)
    and, if that fails, the cold start and Stokes continuation follow; ``summary
    ["initial_guess"]`` says which (``guess``: ``"given"``, and ``start_failed``). A state of
    another grid or unknowns raises :class:`ValueError` naming the mismatch."""
    require_float64()
    if scene.numerics.precision != "float64":
        raise NotImplementedError(
            "numerics.precision = float32 is available only in the benchmarks so far"
            " (steady solves run in float64)"
        )
    from ...executables import stats

    model, params = model_from_scene(scene), params_from_scene(scene)
    if initial is not None:
        from .warmstart import initial_state

        start = initial_state(model, initial)  # a mismatch raises before any compile
    before = stats()
    t0 = time.perf_counter()
    _precompile(model, params)
    compile_s = time.perf_counter() - t0
    programs = {k: v - before[k] for k, v in stats().items()}
    t0 = time.perf_counter()
    if initial is None:
        sol, path, guess_info = solve_robust(model, params, with_info=True)
    else:
        sol, path, guess_info = solve_robust(model, params, *start, with_info=True)
        if not _ok(sol):
            sol, path, guess_info = solve_robust(model, params, with_info=True)
            guess_info = dict(guess_info, start_failed=True)
    cont = guess_info.pop("continuation", None)
    jax.block_until_ready(sol.Y)
    solve_s = time.perf_counter() - t0
    converged = _ok(sol)
    g = model.grid
    St = float(scene.flow.stokes)
    summary = dict(scene=getattr(scene, "name", "scene"), converged=converged)
    if model.nz:
        summary.update(
            dimensions=2,
            newton_iterations=int(sol.steps),
            gmres_iterations_total=int(sol.linear_iterations),
            preconditioner_refreshes=int(sol.jacobian_refreshes),
            initial_guess=guess_info,
            linear_solver=("Newton-Krylov: GMRES right-preconditioned by the lagged exact"
                           " block-tridiagonal factorisation across r of dense z-blocks"),
        )
    else:
        summary.update(newton_iterations=int(sol.steps))
        if initial is not None:
            summary["initial_guess"] = guess_info
    summary.update(
        residual_norm=float(sol.residual_norm),
        stokes=St if math.isfinite(St) else "inf",
        stokes_definition="St = tau_s dU / W, W = distance between bump-centre planes",
        gap_over_radius=g.gap / (0.5 * (g.r_inner + g.r_outer)) if g.kind == "annulus" else 0.0,
        cells=g.n,
    )
    if model.nz:
        summary.update(cells_z=model.nz, depth=model.depth, side_wall_model=model.side_model)
    summary.update(
        effects=dataclasses.asdict(model.effects),
        stokes_continuation=path,
        timing=dict(compile_s=compile_s, solve_s=solve_s, programs=programs),
    )
    fn = _residual(model)
    if not converged:
        summary["warnings"] = []
        summary["geometry_notes"] = []
        summary["validity"] = None
        return CouetteResult(converged=False, profile={}, summary=summary,
                             failure=_failure(model, params, sol, fn, cont))
    post = _post(model, params, sol.Y, sol.z)
    prof, fields, wall = post["profile"], post["fields"], post["wall"]
    validity = _validity(scene, model, wall, prof, fields, post["r_diss"])
    summary["validity"] = validity.block
    summary["warnings"] = validity.warnings
    summary["geometry_notes"] = validity.notes
    if log_validity:
        from ..validity import log_validity as _log

        _log(validity, context=getattr(scene, "name", ""))
    summary["balances"] = post["balances"]
    if model.nz:
        v = wall["v"]  # (2, nz)
        summary["wall_slip_over_dU"] = dict(inner=float(v[0].mean()), outer=float(v[1].mean()))
        vs = post["side_v"][:, 1:-1]
        summary["side_wall_slip_over_dU"] = dict(bottom_max=float(np.abs(vs[0]).max()),
                                                 top_max=float(np.abs(vs[1]).max()))
    else:
        summary["wall_slip_over_dU"] = dict(inner=float(wall["v"][0]),
                                            outer=float(wall["v"][1]))
    if model.effects.gas_momentum:
        src = fields if model.nz else prof
        d = np.abs(src["ug_over_dU"] - src["us_over_dU"])
        summary["max_gas_solid_slip_over_dU"] = float(d.max())
    return CouetteResult(converged=True, profile=prof, summary=summary, fields=fields,
                         Y=sol.Y, z=sol.z, validity=validity)


def continuation(scene, key: str, values, progress: bool = True, log_validity: bool = False):
    """Solve ``scene`` for each value of the dotted ``key`` (e.g. ``"flow.stokes"``, the
    Fig. 2 study), warm-starting each Newton solve from the previous converged state (a cold
    start, then St continuation, when a warm start fails). Returns a list of
    :class:`CouetteResult` (``.profile``; 2D also ``.fields``; ``.validity`` and
    ``summary["validity"]`` the block of each converged point); a key that changes the model
    structure (grid, effects) recompiles. ``log_validity``: log each point's warnings as
    :func:`solve_scene` does, prefixed with ``key=value``."""
    from ..spec import apply_overrides

    results, Y, z = [], None, None
    desc = f"{'2D ' if scene.geometry.dimensions == 2 else ''}sweep {key}"
    for v in progress_bar(list(values), desc=desc, disable=not progress):
        val = f"{v!r}" if isinstance(v, str) else f"{float(v)!r}"
        sc = apply_overrides(scene, [f"{key}={val}"])
        model, params = model_from_scene(sc), params_from_scene(sc)
        sol = None
        if Y is not None and Y.shape == (model.nr + 2, model.block_size):
            sol = solve_couette(model, params, Y, z)
        if sol is None or not _ok(sol):
            sol, _ = solve_robust(model, params)
        ok = _ok(sol)
        prof, fields, validity = {}, None, None
        if ok:
            Y, z = sol.Y, sol.z
            post = _post(model, params, sol.Y, sol.z)
            prof, fields = post["profile"], post["fields"]
            validity = _validity(sc, model, post["wall"], prof, fields, post["r_diss"])
            if log_validity:
                from ..validity import log_validity as _log

                _log(validity, context=f"{key}={v}")
        summary = dict(value=v, newton_iterations=int(sol.steps),
                       validity=None if validity is None else validity.block)
        if model.nz:
            summary["gmres_iterations"] = int(sol.linear_iterations)
        results.append(CouetteResult(converged=ok, profile=prof, fields=fields, Y=sol.Y,
                                     z=sol.z, summary=summary, validity=validity))
    return results


def plot_fields(result: CouetteResult, path, scene=None) -> None:
    """Save the field maps of a converged 2D result: the ``fields.png`` of ``gasgrain
    solve`` (:func:`gasgrain.cli.plots.plot_fields`, with the result's validity outlines;
    ``scene``, optional, gives the coordinate labels of a planar cell)."""
    from ...cli.plots import plot_fields as _plot

    planar = scene is not None and scene.geometry.kind == "planar"
    _plot(result.fields, path, validity=result.validity, planar=planar)
