r"""The forward model of the inverse problems: steady profile and its parameter Jacobian.

One evaluation solves the steady cell, 1D or 2D, and returns the observed profile column
(default :math:`\sqrt{T}/\Delta U`, the depth-averaged profile of P1 Fig. 2-3; in 1D the
profile *is* the depth average) together with its Jacobian with respect to **every** field of
:class:`~gasgrain.scenes.couette.CouetteParams` that acts in the cell's dimension (the
side-wall fields in 2D only), by forward-mode implicit differentiation through
:func:`gasgrain.scenes.couette.steady_state`: one factorisation of the converged Jacobian
(2D: the exact block factorisation across r at the root), one tangent solve per scalar
parameter, never finite differences or an unrolled Newton loop.
Computing all columns at once means one compiled program per model structure serves every
choice of fitted or swept parameters, which matters because compiling dominates the run time;
``wrt`` (:func:`evaluate`, :func:`evaluate_batch`) restricts the columns where they cost run
time, at the price of one more program per choice (:func:`jacobian_choice`: the 2D
sensitivity sweeps, Fig. 3 and the design maps).

Two compiled programs per model (cached on ``CouetteModel.key``):

- a *cold*, batched one: ``vmap`` over a chunk of ``chunk`` parameter sets, each solved from
  the scene's initial guess; the chunk axis is sharded over ``jax.devices()``
  (:mod:`inference.sharding`). A single cold solve runs a chunk of copies;
- a *warm* one for a single parameter set started from a converged neighbour ``(Y0, z0)``:
  the fits' iterations and the continuation that repairs batch members whose cold solve failed.

A 2D cell compiles instead one Newton-Krylov program (warm starts, :func:`_newton_fn`), the
sweep's corrector (:func:`_chord_fn`, on first use) and one program at the root
(:func:`_root_fn`: the Jacobian assembly, its factorisation, the tangent solves of all
parameters as one multi-column solve, and the observed column's Jacobian); a cold 2D solve is
:func:`gasgrain.scenes.couette.solve_robust`. A 2D *sweep* (:func:`evaluate_batch`) runs each
member as a predictor-corrector continuation step (Allgower & Georg 2003, *Introduction to
Numerical Continuation Methods*, SIAM, §2.2-2.3): the predictor is the tangent at the previous
root, :math:`Y_k \approx Y_{k-1} + (\partial Y/\partial\vartheta)\,\Delta\vartheta` in the
parameter table's continuation coordinates :math:`\vartheta` (``PATHS``: ``1/St``, in which
the residual is affine, ``logit e``, ``ln R_diss``, ...; the tangents are the implicit
derivatives the Jacobian of the previous member already computed), made cubic
(Hermite, with the tangents at both previous roots) when the last three members lie on one
straight line in :math:`\vartheta`. The corrector (:func:`_chord_fn`) is the chord iteration
with the exact factorisation at the previous root, Anderson-accelerated
(:func:`gasgrain.solver.solve_chord`): one residual and one block solve per iteration, no
linearisation and no Jacobian-vector products, which near the root costs about half of a
Newton-Krylov step for the same reduction; it refactorises (at most twice) when an iteration
reduces the residual by less than 0.3, and if it still stalls, Newton-Krylov preconditioned by
the same factorisation (:func:`_newton_fn`) continues from its best iterate. It starts from the
predictor (first order: from whichever of predictor and previous root is nearer the root by one
chord step with that factorisation).

The physics backend (steady solve with info, observed profile) is a :class:`Backend`; the
default one serves both dimensions (:func:`gasgrain.scenes.couette.profile` gives the
depth-averaged columns of a 2D cell under the 1D names).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from gasgrain import compilation
from gasgrain import solver as _solver
from gasgrain.progress import progress_bar
from gasgrain.scenes import couette
from gasgrain.scenes.couette import solve as couette_solve
from gasgrain.scenes.couette.parameters import PATHS, active_names

from . import sharding
from .parameters import stack_params


__all__ = ["Backend", "COUETTE", "COUETTE_1D", "COUETTE_FIELDS", "Evaluation", "evaluate",
           "evaluate_batch", "cold_chunk", "field_columns", "jacobian_choice", "wrt_fields",
           "scene_at", "state_validity"]


def _successful(info) -> jnp.ndarray:
    return info.result == _solver.RESULTS.successful


_SUCCESS_CODE = int(jax.tree.leaves(_solver.RESULTS.successful)[0])


def _converged(sol) -> bool:
    """``sol.result == RESULTS.successful`` on the host (no eager JAX operation: a sweep
    member asks this several times)."""
    return int(np.asarray(jax.tree.leaves(sol.result)[0])) == _SUCCESS_CODE


def _robust(model, params):
    sol, _ = couette.solve_robust(model, params)
    return sol.Y, sol.z, _converged(sol)


def _couette_newton(model):
    """``(fn, options)``: the 2D cell's scaled residual and the options of its warm-started
    Newton-Krylov solve -- those of :func:`gasgrain.scenes.couette.solve_couette` (tolerance
    floor, pseudo-time mask, Krylov with the block pattern) with the warm pseudo time step."""
    kw = couette_solve.solver_settings(model.tol, model.max_steps, max(model.grid.n, model.nz),
                                       couette_solve.residual_module(model).ptc_mask(model))
    kw.update(linear_solver="krylov", pattern=model.jacobian_pattern(),
              ptc_dt0=couette.PTC_DT0_WARM)
    return couette.make_residual(model), kw


@dataclasses.dataclass(frozen=True)
class Backend:
    """The physics the inverse problems call (hashable; the Couette cell, 1D or 2D).

    ``steady_with_info(model, params, Y0=None, z0=None) -> ((Y, z), info)``;
    ``observables(model, params, Y, z) -> dict`` of profile columns (``r_over_d`` and the
    observed column); ``successful(info) -> bool array``; ``robust(model, params) ->
    (Y, z, ok)``, a slow but robust cold solve (e.g. Stokes continuation). The 2D cell uses
    ``newton(model) -> (fn, options)`` (its residual ``fn(Y, z, params)`` and the
    :func:`gasgrain.solver.solve_structured` options of a warm start, Krylov) instead of
    ``steady_with_info``: warm solves and the implicit derivatives at the root are built on it.
    """

    steady_with_info: Any = couette.steady_state_with_info
    observables: Any = couette.profile
    successful: Any = _successful
    robust: Any = _robust
    newton: Any = _couette_newton


def field_columns(model, params, Y, z) -> dict:
    """The 2D fields as flat columns (row-major over ``(nr, nz)``), with the ``r_over_d``
    and ``z_over_d`` of every point: the observables of point values in depth."""
    obs = couette.observables(model, params, Y, z)
    R, Z = jnp.meshgrid(obs["r_over_d"], obs["z_over_d"], indexing="ij")
    out = {k: jnp.ravel(v) for k, v in obs.items()
           if k not in ("profile", "r_over_d", "z_over_d")}
    return dict(out, r_over_d=jnp.ravel(R), z_over_d=jnp.ravel(Z))


COUETTE = Backend()
COUETTE_1D = COUETTE  # the name of the 1D days; the same backend serves both dimensions
#: point values of the 2D fields (measured rows with ``z_over_d``)
COUETTE_FIELDS = Backend(observables=field_columns)


class Evaluation(NamedTuple):
    """Profile ``y`` (``batch + (n,)``), its pytree Jacobian ``jac`` (a ``CouetteParams``
    whose leaves are ``batch + (n,) + leaf_shape``), the converged state ``Y, z``, ``ok``
    (converged) and Newton ``steps``. Leaves are numpy arrays."""

    y: np.ndarray
    jac: Any
    Y: np.ndarray
    z: np.ndarray
    ok: np.ndarray
    steps: np.ndarray


def _active_spec(model, params, wrt=None):
    """Filter of the parameter fields that act in ``model``'s dimension (and, with ``wrt``,
    a tuple of field names from :func:`wrt_fields`, only those)."""
    names = set(active_names(model.dimensions))
    if wrt is not None:
        names &= set(wrt)
    return jax.tree_util.tree_map_with_path(
        lambda path, _: path[0].name in names, params)


def _make_core(model, column, backend, warm, wrt=None):
    def f(params, Y0, z0):
        if warm:
            (Y, z), info = backend.steady_with_info(model, params, Y0, z0)
        else:
            (Y, z), info = backend.steady_with_info(model, params)
        y = backend.observables(model, params, Y, z)[column]
        return y, (y, Y, z, backend.successful(info), info.steps)

    def core(params, Y0, z0):
        # tangents only for the fields that act (a 1D cell ignores the side walls)
        diff, rest = eqx.partition(params, _active_spec(model, params, wrt))
        g = lambda d, Y0, z0: f(eqx.combine(d, rest), Y0, z0)  # noqa: E731
        jac, (y, Y, z, ok, steps) = jax.jacfwd(g, has_aux=True)(diff, Y0, z0)
        ok = ok & jnp.all(jnp.isfinite(y))
        return y, jac, Y, z, ok, steps

    return core


@functools.lru_cache(maxsize=16)
def _warm_fn(model, column, backend, wrt=None):
    return compilation.jit(_make_core(model, column, backend, warm=True, wrt=wrt))


@functools.lru_cache(maxsize=16)
def _root_fn(model, column, backend, wrt=None):
    r"""Jitted ``(params, Y, z) -> (y, jac, dY, dz, lu)`` at a converged 2D root.

    Implicit function theorem (Griewank & Walther 2008, *Evaluating Derivatives*, §15.1):
    :math:`\partial(Y, z)/\partial p = -J^{-1}\,\partial F/\partial p` for the flat vector
    ``p`` of the active parameters, with ONE assembly and factorisation of the exact Jacobian
    ``J`` at the root and one multi-column solve for every parameter; then the observed column
    ``y`` and its pytree Jacobian ``jac`` (leaves ``(n_y,) + leaf_shape``). ``dY (P, n, m)``,
    ``dz (P, k)`` (the state's tangents, the next sweep member's predictor) and the factors
    ``lu`` (its first preconditioner) are returned too."""
    fn, kw = backend.newton(model)
    pattern = kw.get("pattern")

    def run(params, Y, z):
        diff, rest = eqx.partition(params, _active_spec(model, params, wrt))
        flat, unravel = ravel_pytree(diff)

        def F(Y_, z_, fl):
            return fn(Y_, z_, eqx.combine(unravel(fl), rest))

        # ONE linearisation of the residual in (Y, z, p) serves the assembly (its (Y, z)
        # part, a linear map, assembled by coloured products) and dF/dp (its p part)
        _, lin = jax.linearize(F, Y, z, flat)
        zY, zz, zp = jnp.zeros_like(Y), jnp.zeros_like(z), jnp.zeros_like(flat)
        # its (Y, z) part and its p part as maps of their own: the linearisation of a linear
        # map in some of its arguments holds the others as symbolic zeros, so neither part
        # computes the other's (zero) contributions
        lin_Yz = jax.linearize(lambda a, b: lin(a, b, zp), zY, zz)[1]
        lin_p = jax.linearize(lambda e: lin(zY, zz, e), zp)[1]
        J_fn = lambda a, b, _: lin_Yz(a, b)  # noqa: E731
        if isinstance(fn, _solver.StructuredResidual):  # its dense and global rows alone
            J_fn = _solver.StructuredResidual(J_fn, lambda a, b, _: fn.rows(a, b, params))
        jac = _solver.structured_jacobian(J_fn, Y, z, None, pattern)
        eye = jnp.eye(flat.shape[0], dtype=flat.dtype)
        dF_loc, dF_glob = jax.vmap(lin_p)(eye)
        # the factors and all P tangent columns from one block sweep (with A^{-1} C)
        lu, x, w = _solver.factor_bordered_solve(jac, -jnp.moveaxis(dF_loc, 0, -1),
                                                 -dF_glob.T)
        dY, dz = jnp.moveaxis(x, -1, 0), w.T

        def h(Y_, z_, fl):
            return backend.observables(model, eqx.combine(unravel(fl), rest), Y_, z_)[column]

        y, lin_h = jax.linearize(h, Y, z, flat)
        dy = jax.vmap(lin_h)(dY, dz, eye)  # (P, n_y)
        jac = jax.vmap(unravel, in_axes=1)(dy)
        return y, jac, dY, dz, lu

    return compilation.jit(run)


def _choose_start(fn, params, Ya, za, Yb, zb, lu, select):
    r"""``(Y0, z0, took_a)``: ``(Ya, za)`` (a predictor) or, if ``select``, ``(Yb, zb)`` (the
    previous root) when that is nearer the root by the chord-Newton estimate
    :math:`\|\tilde J^{-1} F\|_\infty` with ``lu`` as :math:`\tilde J` (a non-finite one
    loses; the residual itself is a poor judge: one stiff row near a wall can dominate it
    while the state is ten times closer). Traced inside the correctors' programs."""

    def norm(Y_, z_):
        dY, dz = lu.solve(*fn(Y_, z_, params))
        r = jnp.maximum(jnp.max(jnp.abs(dY)), jnp.max(jnp.abs(dz), initial=0.0))
        return jnp.where(jnp.isfinite(r), r, jnp.inf)

    took_a = jax.lax.cond(select, lambda: norm(Ya, za) <= norm(Yb, zb),
                          lambda: jnp.asarray(True))
    return jnp.where(took_a, Ya, Yb), jnp.where(took_a, za, zb), took_a


@functools.lru_cache(maxsize=16)
def _newton_fn(model, backend):
    r"""Jitted warm Newton-Krylov solve of a 2D cell, ``(params, Ya, za, Yb, zb, lu, refresh,
    select) -> (solution, took_a)``: it starts from the choice of :func:`_choose_start`,
    preconditioned by ``lu`` until the solver's refresh rules replace it (``refresh``:
    assemble at the start instead). One program for every warm start of the model."""
    fn, kw = backend.newton(model)

    def run(params, Ya, za, Yb, zb, lu, refresh, select):
        Y0, z0, took_a = _choose_start(fn, params, Ya, za, Yb, zb, lu, select)
        sol = _solver.solve_structured(fn, Y0, z0, params, **kw, preconditioner=lu,
                                       refresh_first=refresh)
        return sol, took_a

    return compilation.jit(run)


@functools.lru_cache(maxsize=16)
def _chord_fn(model, backend):
    r"""Jitted corrector of a sweep member, ``(params, Ya, za, Yb, zb, lu, select) ->
    (solution, took_a)``: the start of :func:`_choose_start`, then the chord iteration with
    ``lu`` (the exact factorisation at the previous root), Anderson-accelerated
    (:func:`gasgrain.solver.solve_chord`): one residual and one block solve per iteration, no
    linearisation, to the Newton tolerance. It gives up early (stall or divergence) with its
    best iterate, from which :func:`_newton_fn` then continues."""
    fn, kw = backend.newton(model)

    def run(params, Ya, za, Yb, zb, lu, select):
        Y0, z0, took_a = _choose_start(fn, params, Ya, za, Yb, zb, lu, select)
        sol = _solver.solve_chord(fn, Y0, z0, params, lu, rtol=kw["rtol"], atol=kw["atol"],
                                  max_steps=CHORD_MAX_STEPS, depth=CHORD_DEPTH,
                                  pattern=kw.get("pattern"), max_refreshes=CHORD_REFRESHES)
        return sol, took_a

    return compilation.jit(run)


#: the sweep's chord corrector (:func:`_chord_fn`): iterations at most and Anderson depth
CHORD_MAX_STEPS = 24
CHORD_DEPTH = 4
CHORD_REFRESHES = 2


class _Root(NamedTuple):
    """A converged 2D member, as the next member of a sweep uses it: its continuation
    coordinates ``u`` and ``dp/du`` (flat, active parameters; :func:`_path_coordinates`;
    host), and on the device its state, tangents ``dY, dz`` per unit of the parameters
    ``p`` and the factorisation ``lu`` of the Jacobian at the root."""

    u: np.ndarray
    dpdu: np.ndarray
    Y: Any
    z: Any
    dY: Any
    dz: Any
    lu: Any


def _flat_paths(model, params, wrt=None) -> list[str]:
    """The continuation coordinate (:data:`gasgrain.scenes.couette.parameters.PATHS`: "log",
    "logit", "identity" or "inverse") of each entry of the flat active parameter vector
    (:func:`jax.flatten_util.ravel_pytree` order)."""
    diff, _ = eqx.partition(params, _active_spec(model, params, wrt))
    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(diff)[0]:
        out += [PATHS.get(path[0].name, "identity")] * int(np.size(leaf))
    return out


def _path_coordinates(model, params, wrt=None):
    r"""``(u, dp/du)`` of the flat active parameters in the sweeps' continuation coordinates
    (:data:`~gasgrain.scenes.couette.parameters.PATHS`: ``ln`` on (0, inf), ``logit`` on
    (0, 1), ``1/p`` for ``stokes``, in which the residual is affine); numpy, on the host (the
    :func:`jax.flatten_util.ravel_pytree` order, without its eager device operations)."""
    diff, _ = eqx.partition(params, _active_spec(model, params, wrt))
    leaves = [np.ravel(np.asarray(x, dtype=float)) for x in jax.tree.leaves(diff)]
    p = np.concatenate(leaves) if leaves else np.zeros(0)
    kind = np.array(_flat_paths(model, params, wrt))
    log, logit, inv = kind == "log", kind == "logit", kind == "inverse"
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u = np.where(log, np.log(p), np.where(logit, np.log(p) - np.log1p(-p),
                                               np.where(inv, 1.0 / p, p)))
        dpdu = np.where(log, p, np.where(logit, p * (1.0 - p), np.where(inv, -p * p, 1.0)))
    return u, dpdu


def _zero_lu(Y, z):
    n, m = np.shape(Y)
    return _solver.BorderedLU.zeros(n, m, np.shape(z)[0], jnp.result_type(Y))


def _root_record(u_dpdu, Y, z, dY, dz, lu) -> _Root:
    u, dpdu = u_dpdu
    return _Root(u, np.where(np.isfinite(dpdu), dpdu, 0.0), Y, z, dY, dz, lu)


@compilation.jit
def _extrapolate(Y1, z1, dY1, dz1, w1, Y0, z0, dY0, dz0, w0, du, e, h, t, hermite):
    r"""The predictor of :func:`_predict` on the device: the tangent step
    :math:`Y_1 + \sum_j \Delta u_j\,\partial Y_1/\partial u_j` (tangents per unit ``p``
    times ``w = dp/du``), plus, if ``hermite``, the cubic Hermite terms: with the tangents
    along the line :math:`T = (\partial Y/\partial u)\cdot e`,
    :math:`A = (Y_0 - Y_1 + h T_1)/h^2`, :math:`B = (T_0 - T_1)/h`, the cubic through
    :math:`Y(-h) = Y_0`, :math:`Y'(-h) = T_0` is
    :math:`Y_1 + T_1 t + (3A + B) t^2 + (2A + B) t^3 / h`."""

    def one(x1, x0, d1, d0):
        step = jnp.tensordot(du * w1, d1, axes=1)
        T1, T0 = jnp.tensordot(e * w1, d1, axes=1), jnp.tensordot(e * w0, d0, axes=1)
        A = (x0 - x1 + h * T1) / h**2
        B = (T0 - T1) / h
        return x1 + step + jnp.where(hermite, (3.0 * A + B) * t**2 + (2.0 * A + B) / h * t**3,
                                     0.0)

    return one(Y1, Y0, dY1, dY0), one(z1, z0, dz1, dz0)


def _predict(prev: _Root, prev2: _Root | None, u, info: dict | None = None):
    r"""Predictor at continuation coordinates ``u`` (:func:`_path_coordinates`) from the
    last root (tangent, first order) and, when the last three members are collinear in
    ``u``, the one before it (cubic Hermite: the cubic through both roots with both
    tangents, exact on cubic paths; extrapolation error :math:`O(\Delta u^4)` against
    :math:`O(\Delta u^2)` of the tangent). The line test runs on the host, the arithmetic
    on the device (:func:`_extrapolate`, no transfer of the states). ``None`` if ``u``
    cannot be compared (not finite)."""
    du = u - prev.u
    if not np.all(np.isfinite(du)):
        return None
    e, h, t, hermite, older = np.zeros_like(du), 1.0, 0.0, False, prev
    if prev2 is not None:
        d0 = prev.u - prev2.u
        hn = float(np.linalg.norm(d0))
        if np.all(np.isfinite(d0)) and hn > 0:
            en = d0 / hn
            tn = float(du @ en)
            if np.linalg.norm(du - tn * en) <= 1e-9 * max(abs(tn), hn):  # on the same line
                e, h, t, hermite, older = en, hn, tn, True, prev2
                if info is not None:
                    info["hermite"] = True
    return _extrapolate(prev.Y, prev.z, prev.dY, prev.dz, prev.dpdu, older.Y, older.z,
                        older.dY, older.dz, older.dpdu, du, e, np.float64(h), np.float64(t),
                        np.asarray(hermite))


def _at_root(model, params, Y, z, ok, steps, column, backend, u_dpdu=None, pending=None,
             wrt=None):
    """The :class:`Evaluation` and :class:`_Root` at a converged state: the outputs of
    :func:`_root_fn` (``pending``: already dispatched for this state) fetched to the host."""
    if pending is None:
        pending = _root_fn(model, column, backend, wrt)(params, Y, z)
    y, jac, dY, dz, lu = pending
    # one transfer for everything the host needs (the state, tangents and factors stay on
    # the device for the next member of a sweep)
    yh, jach, Yh, zh = jax.device_get((y, jac, Y, z))
    ok = ok and bool(np.all(np.isfinite(yh)))
    ev = Evaluation(yh, jach, Yh, zh, np.asarray(ok), np.asarray(steps))
    if not ok:
        return ev, None
    if u_dpdu is None:
        u_dpdu = _path_coordinates(model, params, wrt)
    return ev, _root_record(u_dpdu, Y, z, dY, dz, lu)


class _Pending(NamedTuple):
    """A sweep member whose outputs are still on the device (fetched together at the end of
    the sweep, :func:`_fetch`): the root program's outputs, the state, and the corrector's
    diagnostics."""

    y: Any
    jac: Any
    Y: Any
    z: Any
    info: dict
    host: dict


def _fetch(pending: list) -> list:
    """:class:`Evaluation` of every :class:`_Pending` (one transfer for all), ``ok`` also
    requiring a finite profile; their diagnostics appended to :data:`LAST_SWEEP`."""
    got = jax.device_get([(p.y, p.jac, p.Y, p.z, p.info) for p in pending])
    out = []
    for p, (y, jac, Y, z, info) in zip(pending, got):
        ok = p.host["ok"] and bool(np.all(np.isfinite(y)))
        out.append(Evaluation(y, jac, Y, z, np.asarray(ok), np.asarray(int(info["steps"]))))
        hist = info["hist"]
        LAST_SWEEP.append(dict(steps=int(info["steps"]),
                               gmres=0 if p.host["chord_ok"] else int(info["its"]),
                               chord=int(info["chord"]), chord_ok=p.host["chord_ok"],
                               history=hist[np.isfinite(hist)],
                               refreshes=int(info["refreshes"]), predictor=bool(info["took"]),
                               hermite=p.host["hermite"], ok=ok, newton_s=p.host["newton_s"]))
    return out


def _continuation_step(model, params, column, backend, prev, prev2, u_dpdu, wrt=None):
    """One sweep member from the last roots ``prev``, ``prev2`` (predictor-corrector, module
    docstring): ``(_Pending, _Root)``, or ``(None, None)`` if the corrector failed.

    The host waits only for the corrector's convergence flag: the predictor runs on the
    device, the root program is queued right behind the corrector (JAX dispatches
    asynchronously; it is discarded if the chord gave up), and the root's outputs stay on
    the device, so the next member is dispatched while this one's Jacobian is computed."""
    u = u_dpdu[0]
    how = {}
    pred = _predict(prev, prev2, u, how)
    Ya, za = (prev.Y, prev.z) if pred is None else pred
    # a Hermite predictor (three members on a line) is trusted without the comparison
    select = np.asarray(pred is not None and not how.get("hermite", False))
    t0 = time.perf_counter()
    chord, took = _chord_fn(model, backend)(params, Ya, za, prev.Y, prev.z, prev.lu, select)
    root = _root_fn(model, column, backend, wrt)
    pending = root(params, chord.Y, chord.z)
    sol, chord_ok = chord, _converged(chord)
    if not chord_ok:  # Newton-Krylov from the chord's best iterate or the start
        sol, _ = _newton_fn(model, backend)(params, chord.Y, chord.z, Ya, za, prev.lu,
                                            np.asarray(False), np.asarray(True))
        if not _converged(sol):
            return None, None
        pending = root(params, sol.Y, sol.z)
    y, jac, dY, dz, lu = pending
    info = dict(steps=sol.steps, its=sol.linear_iterations, chord=chord.steps,
                hist=sol.residual_history, refreshes=sol.jacobian_refreshes, took=took)
    host = dict(ok=True, chord_ok=chord_ok, hermite=how.get("hermite", False),
                newton_s=time.perf_counter() - t0)
    return _Pending(y, jac, sol.Y, sol.z, info, host), _root_record(u_dpdu, sol.Y, sol.z, dY,
                                                                     dz, lu)


def _evaluate_2d_full(model, params, Y0, z0, column, backend, host_params=None, wrt=None):
    """``(Evaluation, _Root or None)`` of a 2D cell: cold (robust solve) without a start,
    warm from ``(Y0, z0)``. ``host_params``: the same parameters as numpy leaves (their
    transforms are computed on the host)."""
    u_dpdu = _path_coordinates(model, params if host_params is None else host_params, wrt)
    if Y0 is None:
        Y, z, ok = backend.robust(model, params)
        steps = -1
    else:
        Y0, z0 = jnp.asarray(Y0), jnp.asarray(z0)
        sol, _ = _newton_fn(model, backend)(params, Y0, z0, Y0, z0, _zero_lu(Y0, z0),
                                            jnp.asarray(True), jnp.asarray(False))
        Y, z, ok, steps = sol.Y, sol.z, _converged(sol), int(sol.steps)
    return _at_root(model, params, Y, z, ok, steps, column, backend, u_dpdu, wrt=wrt)


def _evaluate_2d(model, params, Y0, z0, column, backend, wrt=None) -> Evaluation:
    """2D: Newton-Krylov from ``(Y0, z0)`` (or the default guess, then the robust solve),
    then the implicit Jacobian at the root."""
    return _evaluate_2d_full(model, params, Y0, z0, column, backend, wrt=wrt)[0]


#: per warm sweep member of the last 2D sweeps (diagnostics for the benchmarks): Newton
#: steps, GMRES iterations, preconditioner refreshes, whether the predictor was the start
LAST_SWEEP: list = []
#: wall time of every member of the last 2D sweep (the first one a cold evaluation)
LAST_SWEEP_MEMBER_S: list = []


@functools.lru_cache(maxsize=16)
def _cold_fn(model, column, backend, chunk, wrt=None):
    core = _make_core(model, column, backend, warm=False, wrt=wrt)
    return compilation.jit(jax.vmap(lambda p: core(p, None, None)))


def cold_chunk(chunk: int = 8) -> int:
    """The chunk size actually used: ``chunk`` rounded up to a multiple of the device count."""
    nd = len(jax.devices())
    return int(-(-max(int(chunk), 1) // nd) * nd)


def _to_numpy(ev) -> Evaluation:
    return Evaluation(*jax.tree.map(np.asarray, tuple(ev)))


def _take(ev: Evaluation, i) -> Evaluation:
    return Evaluation(*jax.tree.map(lambda a: a[i], tuple(ev)))


def wrt_fields(names) -> tuple[str, ...] | None:
    """The parameter fields of ``names`` (scalar names, vector fields or scene keys, as
    :func:`inference.parameters.expand_names` reads them; ``k1_2`` means the field ``k1``),
    sorted: the ``wrt`` of :func:`evaluate` and :func:`evaluate_batch`. None stays None
    (every field that acts)."""
    if names is None:
        return None
    from gasgrain.scenes.couette.parameters import row

    from .parameters import expand_names

    return tuple(sorted({row(n).name for n in expand_names(names)}))


def jacobian_choice(model, names):
    """The ``wrt`` a caller that needs the columns ``names`` only should pass: ``names`` on a
    2D cell, whose tangent solves at the root cost in proportion to the columns (20 -> 7
    parameters: the Jacobian at the root about 20 % cheaper at 64 x 16); None (every column)
    in 1D, where one compiled program serving every choice costs less than the columns."""
    return names if model.nz else None


def evaluate(model, params, Y0=None, z0=None, *, column: str = "sqrtT_over_dU",
             backend: Backend = COUETTE, chunk: int = 8, wrt=None) -> Evaluation:
    """Profile and Jacobian at one parameter set (unbatched ``CouetteParams``).

    ``wrt``: the parameters of the Jacobian (names as :func:`wrt_fields` reads them; default
    every field that acts in the cell). Fewer columns cost less at every evaluation (2D:
    fewer tangent solves at the root) but compile one more program per choice.

    Warm-started from ``(Y0, z0)`` when given. Otherwise, 1D: a cold solve (a chunk of copies
    of the batched program, so no extra compilation), and if that fails the backend's robust
    solve followed by a warm evaluation. 2D: warm, the Newton-Krylov program of
    :func:`_newton_fn` from ``(Y0, z0)``; cold, the robust solve of ``gasgrain solve`` (1D
    profile as the guess, Stokes continuation if needed); then the implicit Jacobian at the
    root (:func:`_root_fn`).
    Check ``ok`` in the result.
    """
    wrt = wrt_fields(wrt)
    if model.nz:
        return _evaluate_2d(model, params, Y0, z0, column, backend, wrt)
    if Y0 is not None:
        return _to_numpy(_warm_fn(model, column, backend, wrt)(params, jnp.asarray(Y0),
                                                               jnp.asarray(z0)))
    ev = evaluate_batch(model, stack_params([params]), column=column, backend=backend,
                        chunk=chunk, progress=False, repair=False, wrt=wrt)
    ev = _take(ev, 0)
    if not bool(ev.ok):
        Y, z, ok = backend.robust(model, params)
        if ok:
            return evaluate(model, params, Y, z, column=column, backend=backend, wrt=wrt)
    return ev


def _varying_fields(host) -> set:
    """Fields whose values differ along the batch (numpy leaves, leading batch axis)."""
    out = set()
    for path, leaf in jax.tree_util.tree_flatten_with_path(host)[0]:
        a = np.asarray(leaf)
        if a.shape[0] > 1 and not np.all(a == a[:1]):
            out.add(path[0].name)
    return out


def _sweep(model, params_batch, n, column, backend, progress, wrt=None) -> Evaluation:
    """2D sweep: each member a continuation step from the last converged ones (predictor-
    corrector, module docstring; :func:`_continuation_step`); a member whose step fails is
    solved cold. The members' outputs are fetched from the device at the end. With ``wrt``
    the fields that vary along the batch are differentiated too (the predictor's tangents)
    and then dropped from the Jacobians."""
    host = jax.tree.map(np.asarray, params_batch)
    keep = wrt
    if wrt is not None:
        wrt = tuple(sorted(set(wrt) | (_varying_fields(host)
                                       & set(active_names(model.dimensions)))))
    out, prev, prev2 = [], None, None
    LAST_SWEEP.clear()
    LAST_SWEEP_MEMBER_S.clear()
    for i in progress_bar(range(n), desc="warm-started solves", disable=not progress):
        ev, t0 = None, time.perf_counter()
        ph = jax.tree.map(lambda a, i=i: np.asarray(a[i]), host)  # host leaves: no eager ops
        p = jax.device_put(ph)  # one transfer for the member's jitted calls
        if prev is not None:
            ev, root = _continuation_step(model, p, column, backend, prev, prev2,
                                          _path_coordinates(model, ph, wrt), wrt)
        if ev is None:
            ev, root = _evaluate_2d_full(model, p, None, None, column, backend,
                                         host_params=ph, wrt=wrt)
        if root is not None:
            prev, prev2 = root, prev
        LAST_SWEEP_MEMBER_S.append(time.perf_counter() - t0)
        out.append(ev)
    t0 = time.perf_counter()
    done = iter(_fetch([e for e in out if isinstance(e, _Pending)]))
    out = [next(done) if isinstance(e, _Pending) else e for e in out]
    for i, ev in enumerate(out):  # a non-finite profile at a converged state: solve cold
        if not bool(ev.ok):
            ph = jax.tree.map(lambda a, i=i: np.asarray(a[i]), host)
            out[i] = _evaluate_2d_full(model, jax.device_put(ph), None, None, column, backend,
                                       host_params=ph, wrt=wrt)[0]
    if LAST_SWEEP_MEMBER_S:  # the final transfer belongs to the sweep's time
        LAST_SWEEP_MEMBER_S[-1] += time.perf_counter() - t0
    ev = Evaluation(*jax.tree.map(lambda *xs: np.stack(xs), *[tuple(e) for e in out]))
    if keep is not None:  # the Jacobian of the fields asked for only
        jac = jax.tree_util.tree_map_with_path(
            lambda path, x: x if path[0].name in keep else None, ev.jac)
        ev = ev._replace(jac=jac)
    return ev


def _interp_params(a, b, t):
    return jax.tree.map(lambda x, y: (1 - t) * jnp.asarray(x) + t * jnp.asarray(y), a, b)


def _repair(model, params_batch, ev, column, backend, min_step=1.0 / 16, progress=False,
            wrt=None):
    """Warm-started continuation for the members whose cold solve failed: each is solved from
    the nearest converged member (by index), along the straight line between the two
    parameter sets, with the step halved after a failed solve (down to ``min_step``)."""
    n = ev.ok.shape[0]
    ok = ev.ok.copy()
    out = [list(x) for x in zip(*[list(a) for a in (ev.y, ev.Y, ev.z, ev.ok, ev.steps)])]
    jac_rows = {}
    failed = [i for i in range(n) if not ok[i]]
    for i in progress_bar(failed, desc="continuation", disable=not progress):
        good = np.flatnonzero(ok)
        if good.size == 0:
            break
        j = int(good[np.argmin(np.abs(good - i))])
        start = jax.tree.map(lambda a: a[j], params_batch)
        target = jax.tree.map(lambda a: a[i], params_batch)
        Y, z = out[j][1], out[j][2]
        t, dt, res = 0.0, 1.0, None
        while t < 1.0 and dt >= min_step:
            tn = min(1.0, t + dt)
            trial = evaluate(model, _interp_params(start, target, tn), Y, z, column=column,
                             backend=backend, wrt=wrt)
            if bool(trial.ok):
                t, Y, z, res = tn, trial.Y, trial.z, trial
            else:
                dt *= 0.5
        if t >= 1.0 and res is not None:
            ok[i] = True
            out[i] = [res.y, res.Y, res.z, True, res.steps]
            jac_rows[i] = res.jac
    if not jac_rows:
        return ev
    y, Y, z, okv, steps = (np.stack(c) for c in zip(*out))

    def fix(leaf_batch, *rows):
        leaf_batch = np.array(leaf_batch)
        for k, r in zip(jac_rows, rows):
            leaf_batch[k] = r
        return leaf_batch

    jac = jax.tree.map(fix, ev.jac, *jac_rows.values())
    return Evaluation(y, jac, Y, z, okv.astype(bool), steps)


def evaluate_batch(model, params_batch, *, column: str = "sqrtT_over_dU",
                   backend: Backend = COUETTE, chunk: int = 8, progress: bool = True,
                   repair: bool = True, shard: bool = True, wrt=None) -> Evaluation:
    """Profiles and Jacobians for a batch of parameter sets (leading axis of every leaf).

    ``wrt``: the parameters of the Jacobians, as in :func:`evaluate` (default: all that act).

    The batch is cut into chunks of :func:`cold_chunk` members (the last one padded by
    repeating its final member), each solved cold by one ``vmap``-ed call with its chunk axis
    sharded over the local devices (``shard=True``), with a progress bar over chunks. Members
    that did not converge are then repaired by warm-started continuation (``repair=True``).

    A 2D cell is swept instead, in the batch's order: each member is a predictor-corrector
    continuation step from the last converged ones (module docstring; the first member cold,
    see :func:`evaluate`): 2-9 chord iterations on the previous root's factorisation (one
    refactorisation where the predictor is poor) where a cold 2D solve takes ~6 Newton-Krylov
    steps and two factorisations; a failed step falls back to Newton-Krylov, then to a cold
    solve. Order the batch along a path (e.g. St descending) for the best predictions.
    """
    leaves = jax.tree.leaves(params_batch)
    n = int(np.shape(leaves[0])[0])
    wrt = wrt_fields(wrt)
    if model.nz:
        return _sweep(model, params_batch, n, column, backend, progress, wrt)
    c = cold_chunk(chunk)
    fn = _cold_fn(model, column, backend, c, wrt)
    pieces = []
    starts = list(range(0, n, c))
    host = jax.tree.map(np.asarray, params_batch)  # slice on the host: no eager device ops
    for s in progress_bar(starts, desc="batched solves", disable=not progress):
        idx = np.minimum(np.arange(s, s + c), n - 1)
        part = jax.tree.map(lambda a: a[idx], host)
        if shard:
            part = sharding.shard_batch(part)
        res = sharding.gather(fn(part))
        pieces.append(jax.tree.map(lambda a: a[: min(c, n - s)], res))
    ev = Evaluation(*jax.tree.map(lambda *xs: np.concatenate(xs), *[tuple(p) for p in pieces]))
    if repair and not ev.ok.all() and ev.ok.any():
        ev = _repair(model, params_batch, ev, column, backend, progress=progress, wrt=wrt)
    return ev


#: scene keys that the validity criteria read from the scene and a parameter set can change
_VALIDITY_KEYS = ("stokes", "k1", "rdiss_scale", "log_eps_m")


def scene_at(scene, params):
    """``scene`` with the values of the parameters the validity criteria read from a scene
    (``flow.stokes``, ``gas.k1``, ``gas.rdiss_scale``, ``gas.eps_m``) taken from ``params``
    (an unbatched ``CouetteParams``), so that the criteria of a state solved at ``params``
    are judged with its own Stokes number and Sangani coefficients; the scene as given when
    the values do not make a valid scene."""
    import math

    from gasgrain.scenes.couette.parameters import DRY_STOKES
    from gasgrain.scenes.spec import SceneError, scene_from_dict, scene_to_dict

    data = scene_to_dict(scene)
    st = float(np.asarray(params.stokes))
    data["flow"]["stokes"] = math.inf if st >= DRY_STOKES else st
    data["gas"]["k1"] = [float(x) for x in np.asarray(params.k1)]
    data["gas"]["rdiss_scale"] = float(np.asarray(params.rdiss_scale))
    data["gas"]["eps_m"] = math.exp(float(np.asarray(params.log_eps_m)))
    try:
        return scene_from_dict(data)
    except SceneError:
        return scene


def state_validity(scene, model, params, Y, z):
    """The validity block (:class:`gasgrain.scenes.validity.Validity`) of the converged state
    ``(Y, z)`` of ``model`` at ``params`` (unbatched): what ``gasgrain solve`` reports for its
    solution, from the same post-processing program (profile, wall slip, Sangani's R_diss)
    and :func:`gasgrain.scenes.validity.assess_scene` on :func:`scene_at`."""
    post = couette_solve._post(model, params, jnp.asarray(Y), jnp.asarray(z))
    return couette_solve._validity(scene_at(scene, params), model, post["wall"],
                                   post["profile"], post["fields"], post["r_diss"])

