r"""Damped Newton solver for structured steady residuals ``fn(Y, z, args) = 0``.

Linear algebra (``linear_solver``)
----------------------------------
``"structured"`` (default): each step assembles the exact bordered block-tridiagonal Jacobian
(:func:`~gasgrain.solver.structured_jacobian.value_and_structured_jacobian`), factorises it
directly (:func:`~gasgrain.solver.block_tridiagonal.factor_bordered`) and solves
:math:`J\,\delta = -F`.

``"krylov"``: inexact Newton–Krylov. The operator is the matrix-free JVP of the residual (one
``jax.linearize`` per step); GMRES (:mod:`~gasgrain.solver.gmres`) is right-preconditioned by
the block factorisation of the Jacobian *at an earlier iterate* (with its pseudo-time shift),
which is refreshed only when it stops paying: when GMRES needed more than
``refresh_iterations`` steps or did not converge (then the step is retried at once with a
fresh factorisation), or when the Newton residual fails to fall by ``stall_ratio`` after the
pseudo-time phase. The forcing term is :math:`\|J\delta + F\|_2 \le \eta\|F\|_2` with
:math:`\eta` = ``krylov_rtol`` (and never tighter than a tenth of the Newton tolerance).
Unpreconditioned GMRES stalls on these Jacobians already at ``n = 32`` cells; with the lagged
factorisation it needs a few products per step, independently of the grid (Knoll & Keyes 2004,
J. Comput. Phys. 193, 357, §3.1: "lagged" or "frozen" Jacobian preconditioning).
A factorisation known before the solve (``preconditioner``, e.g. the exact one at a
converged neighbour in a parameter sweep) replaces the first assembly: with ``refresh_first``
False the first GMRES runs on it, and it is refreshed by the rules above only once it stops
paying.

``"dense"``: ``jax.jacfwd`` + ``jnp.linalg.solve`` (a baseline for benchmarks).

Globalisation
-------------
*Backtracking line search* (``line_search=True``) on the merit :math:`f = \|F\|_2^2`: a trial
:math:`y + \lambda\delta` (projected onto the optional box ``[lower, upper]``) is accepted when
it is finite and satisfies the Armijo condition
:math:`f(y + \lambda\delta) \le (1 - 2 c\lambda) f(y)`, :math:`c = 10^{-4}` (for the Newton
direction :math:`\nabla f\cdot\delta = -2f`). Otherwise :math:`\lambda` is halved, down to
``min_step``. A non-finite trial counts as "too big" and is halved too
(Dennis & Schnabel 1996, *Numerical Methods for Unconstrained Optimization and Nonlinear
Equations*, §6.3).

*Pseudo-transient continuation* (``ptc_dt0`` set): solve :math:`(J + I/\Delta t)\delta = -F`
(shift on the local equations, optionally masked by ``ptc_mask``) with switched evolution
relaxation :math:`\Delta t_{k+1} = \Delta t_k \|F_k\|/\|F_{k+1}\|` capped at ``ptc_dt_max``
(Kelley & Keyes 1998, SIAM J. Numer. Anal. 35, 508, Eq. 1.4; Mulder & Van Leer 1985). It
assumes :math:`\dot y = -F(y)` is stable, i.e. that the residual is written with the sign of a
dissipative operator (``-(a u')' + ...``). The line search then only rejects non-finite trials
(the shifted direction need not descend on :math:`f`). Once :math:`\Delta t` is large this is
plain Newton, so the final convergence is still quadratic.

Convergence (scaled max-norms)
------------------------------
Converged when :math:`\|F\|_\infty \le \mathrm{atol} + \mathrm{rtol}\,\|F(y_0)\|_\infty`, or
when the full Newton step is below the round-off floor of the iterate,
:math:`\max_j |\delta_j| / (\mathrm{atol} + \mathrm{rtol}|y_j|) \le 1` (then the step is
taken unconditionally; with continuation, only once :math:`\Delta t` = ``ptc_dt_max``).
``residual_history[k]`` is :math:`\|F\|_\infty` after ``k`` steps.

Everything runs inside one ``jax.lax.while_loop`` (with a nested one for the line search): the
solver is jittable and vmappable over ``args``; on failure the last finite iterate is returned.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._jit import filter_jit

from .block_tridiagonal import BorderedLU, factor_bordered
from .gmres import GMRESResult, gmres
from .structured_jacobian import (
    BlockPattern, BorderedBlockTridiagonal, _assemble, rows_linearisation, trace_residual,
    value_and_structured_jacobian,
)


__all__ = ["RESULTS", "NewtonSolution", "solve_structured"]

_ARMIJO_C = 1e-4


class RESULTS(eqx.Enumeration):
    """Outcome codes of :func:`solve_structured` (compare with ``sol.result == RESULTS.x``)."""

    successful = ""
    max_steps_reached = "The maximum number of Newton steps was reached before convergence."
    nonfinite = "The residual or the Newton direction became non-finite (NaN/inf)."
    line_search_failed = "The line search found no acceptable step above `min_step`."


class NewtonSolution(eqx.Module):
    """Result of :func:`solve_structured`.

    Attributes
    ----------
    Y, z : Array
        Last accepted (finite) iterate; shapes ``(n, m)`` and ``(k,)``.
    result : RESULTS
        Outcome code.
    steps : Array (int)
        Number of accepted Newton steps.
    residual_norm : Array
        :math:`\\|F\\|_\\infty` at ``(Y, z)``.
    residual_history : Array, shape (max_steps + 1,)
        :math:`\\|F\\|_\\infty` after each accepted step, padded with NaN.
    linear_iterations : Array (int)
        GMRES iterations over the whole solve (0 for the direct solvers).
    jacobian_refreshes : Array (int)
        Jacobian assemblies + factorisations (one per step for the direct solvers).
    jacobian : BorderedBlockTridiagonal or None
        The exact (unshifted) Jacobian at ``(Y, z)`` (``"structured"`` only: the solver
        assembles it there anyway); the implicit derivatives reuse it.
    """

    Y: Float[Array, "n m"]
    z: Float[Array, " k"]
    result: RESULTS
    steps: Int[Array, ""]
    residual_norm: Float[Array, ""]
    residual_history: Float[Array, " max_steps+1"]
    linear_iterations: Int[Array, ""]
    jacobian_refreshes: Int[Array, ""]
    jacobian: BorderedBlockTridiagonal | None = None


def _maxabs(*xs):
    return jnp.max(jnp.stack([jnp.max(jnp.abs(x), initial=0.0) for x in xs]))


def _sumsq(*xs):
    return sum(jnp.sum(x**2) for x in xs)


def _all_finite(*xs):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in xs]))


def _dense_direction(fn, Y, z, args, shift):
    """Newton direction with a dense ``jax.jacfwd`` Jacobian (baseline for benchmarks)."""
    n, m = Y.shape

    def flat(v):
        Fl, Fg = fn(v[: n * m].reshape(n, m), v[n * m :], args)
        return jnp.concatenate([Fl.ravel(), Fg])

    v = jnp.concatenate([Y.ravel(), z])
    F = flat(v)
    J = jax.jacfwd(flat)(v)
    s = jnp.concatenate([jnp.broadcast_to(shift, (n, m)).ravel(), jnp.zeros_like(z)])
    d = jnp.linalg.solve(J + jnp.diag(s), -F)
    return (F[: n * m].reshape(n, m), F[n * m :]), (d[: n * m].reshape(n, m), d[n * m :])


def _linearization_template(fn, Y, z, args):
    """The tree structure and leaf types of ``jax.linearize(fn(., ., args), Y, z)[1]``,
    traced on the side (nothing enters the caller's program).

    ``jax.linearize`` returns a ``Partial`` whose leaves are the linearisation's residuals
    (the primal intermediates its tangent map needs) and whose structure holds that map's
    jaxpr. The Newton-Krylov loop carries the leaves of the linearisation at its line-search
    trial to the next step and rebuilds the map there with this structure, so the program
    traces the residual once (its linearisation) instead of a residual for the trial and a
    linearisation for the direction."""
    dynamic, static = eqx.partition(args, eqx.is_array)
    out = {}

    def leaves_of(Y_, z_, dyn):
        a = eqx.combine(dyn, static)
        _, lin = jax.linearize(lambda p, q: fn(p, q, a), Y_, z_)
        lin_leaves, out["tree"] = jax.tree.flatten(lin)
        return lin_leaves

    avals = jax.eval_shape(leaves_of, Y, z, dynamic)
    return out["tree"], avals


def _linearize_as(fn, Y, z, args, template):
    """``fn(Y, z, args)`` and the leaves of its linearisation, checked against ``template``
    (:func:`_linearization_template`)."""
    F, lin = jax.linearize(lambda p, q: fn(p, q, args), Y, z)
    lin_leaves = jax.tree.leaves(lin)
    tree, avals = template
    if (len(lin_leaves) != len(avals) or any(
            jnp.shape(a) != b.shape or jnp.result_type(a) != b.dtype
            for a, b in zip(lin_leaves, avals))):
        raise AssertionError("the linearisation's residuals differ from its template's")
    return F, lin_leaves


def _krylov_direction(lin, rows_lin, Y, z, shift, F_loc, F_glob, lu, refresh, pattern, kopts):
    """Newton direction by GMRES preconditioned with the lagged factorisation ``lu``
    (refactorised first if ``refresh``, and once more if GMRES fails with a stale one).
    ``lin(dY, dz)`` is the linearisation of the residual at ``(Y, z)``; ``rows_lin()`` that
    of its dense and global rows alone, for the assembly (:func:`rows_linearisation`).
    Returns ``(dY, dz), lu, iterations, refactorisations, converged, last_iterations``."""
    n, m = Y.shape
    nm = n * m

    def split(v):
        return v[:nm].reshape(n, m), v[nm:]

    def flat(a, b):
        return jnp.concatenate([a.ravel(), b])

    def refactor():  # the assembly reuses the linearisation of the GMRES operator
        jac = _assemble(lambda t: lin(*t), n, m, z.shape[0], Y.dtype, pattern, rows_lin())
        return factor_bordered(jac.add_to_diagonal(shift))

    def matvec(v):
        dY, dz = split(v)
        a, b = lin(dY, dz)
        return flat(a + shift * dY, b)

    rhs = -flat(F_loc, F_glob)

    def attempt(c):
        lu, k, _res, again, it, nref = c
        lu = jax.lax.cond(again, refactor, lambda: lu)
        res = gmres(matvec, rhs, lambda v: flat(*lu.solve(*split(v))), rtol=kopts["rtol"],
                    atol=kopts["atol"], restart=kopts["restart"],
                    max_restarts=kopts["max_restarts"])
        retry = (~res.converged) & (~again)  # a stale preconditioner failed: refresh once
        return lu, k + 1, res, retry, it + res.iterations, nref + again.astype(nref.dtype)

    zero = jnp.zeros_like(rhs)
    res0 = GMRESResult(
        x=zero, iterations=jnp.array(0), residual_norm=jnp.asarray(jnp.inf, rhs.dtype),
        converged=jnp.asarray(False))
    init = (lu, jnp.array(0), res0, jnp.asarray(refresh), jnp.array(0), jnp.array(0))
    lu, _, res, _, it, nref = jax.lax.while_loop(
        lambda c: (c[1] == 0) | c[3], attempt, init)
    return split(res.x), lu, it, nref, res.converged, res.iterations


@filter_jit
def _solve(fn, Y0, z0, args, opts, max_steps, linear_solver, pattern, kopts, lu_init):
    # Every option in `opts` is a traced array: one compilation serves all option values.
    #
    # Program size (compile time) is dominated by the copies of the residual it contains. The
    # residual is evaluated in ONE place, the line-search trial, and the initial point is the
    # trial of a zero first step. For the structured solver that trial also assembles the
    # Jacobian (one linearisation), which the next step then factorises; for "krylov" it is
    # the linearisation itself, whose residuals the loop carries to the next step's GMRES
    # operator and preconditioner assembly. So the program holds one linearisation (and,
    # "krylov", the applications of its tangent map).
    # The residual's Python code runs once: its jaxpr is shared by every use below (JVP,
    # transposes and batching then work on that jaxpr), and lowered once.
    fn = trace_residual(fn)
    rtol, atol, min_step = opts["rtol"], opts["atol"], opts["min_step"]
    line_search, use_ptc, ptc_dt_max = opts["line_search"], opts["use_ptc"], opts["ptc_dt_max"]
    dtype = Y0.dtype
    n, m = Y0.shape
    lo, hi, mask = opts["lower"], opts["upper"], opts["ptc_mask"]
    Y0 = jnp.clip(Y0, lo, hi)
    krylov = linear_solver == "krylov"
    structured = linear_solver == "structured"

    template = _linearization_template(fn, Y0, z0, args) if krylov else None

    def evaluate(Y, z):
        """Residual at a trial point and what the next direction needs there: the Jacobian
        (structured), the leaves of the linearisation (krylov) or nothing (dense)."""
        if structured:
            return value_and_structured_jacobian(fn, Y, z, args, pattern)
        if krylov:
            return _linearize_as(fn, Y, z, args, template)
        return fn(Y, z, args), None

    # placeholders of the right shapes, built without tracing anything
    k = z0.shape[0]
    F0_loc, F0_glob = jnp.zeros_like(Y0), jnp.zeros_like(z0)
    jac0 = BorderedBlockTridiagonal.zeros(n, m, k, dtype) if structured else None
    if krylov:  # the linearisation's residuals (placeholders until the first pass)
        jac0 = [jnp.zeros(a.shape, a.dtype) for a in template[1]]
    lu0 = None
    if krylov:
        lu0 = BorderedLU.zeros(n, m, k, dtype) if lu_init is None else lu_init
    # refresh_first: assemble and factorise at the initial point (always without a given LU)
    refresh_first = jnp.asarray(krylov) & opts["refresh_first"]
    lin0 = dict(lu=lu0, refresh=refresh_first, iters=jnp.array(0), refreshes=jnp.array(0))
    history = jnp.full((max_steps + 1,), jnp.nan, dtype)
    nan = jnp.asarray(jnp.nan, dtype)
    # (Y, z, F_loc, F_glob, jac, fnorm, ftol, step, first, result, done, history, dt, lin)
    init = (Y0, z0, F0_loc, F0_glob, jac0, nan, nan, jnp.array(0), jnp.asarray(True),
            RESULTS.successful, jnp.asarray(False), history, opts["ptc_dt0"], lin0)

    step_limit = jnp.minimum(opts["step_limit"], max_steps)

    def cond(carry):
        step, first, _result, done = carry[7:11]
        return first | ((~done) & (step < step_limit))

    def body(carry):
        Y, z, F_loc, F_glob, jac, fnorm, ftol, step, first, result, done, history, dt, lin = carry
        shift = jnp.where(use_ptc, mask / dt, 0.0)
        # a tenth of the Newton tolerance in the 2-norm: the linear residual never limits |F|_inf
        lin_atol = 0.1 * ftol
        zero_dir = (jnp.zeros_like(Y), jnp.zeros_like(z))

        def direction(_):
            if krylov:
                ko = dict(kopts, atol=lin_atol)
                d, lu, its, nref, lin_ok, last_its = _krylov_direction(
                    jax.tree.unflatten(template[0], jac),
                    lambda: rows_linearisation(fn, Y, z, args), Y, z, shift, F_loc, F_glob,
                    lin["lu"], lin["refresh"], pattern, ko)
                return d, (lu, its, nref, lin_ok, last_its)
            if linear_solver == "dense":
                return _dense_direction(fn, Y, z, args, shift)[1], None
            return factor_bordered(jac.add_to_diagonal(shift)).solve(-F_loc, -F_glob), None

        # the first pass only evaluates the initial point: no linear solve (for Krylov also
        # no GMRES and no assembly)
        def no_direction(_):
            if krylov:
                z0_ = jnp.array(0)
                return zero_dir, (lin["lu"], z0_, z0_, jnp.asarray(True), z0_)
            return zero_dir, None

        (dY, dz), kinfo = jax.lax.cond(first, no_direction, direction, None)
        dir_ok = _all_finite(dY, dz)
        dY = jnp.where(dir_ok, dY, 0.0)
        dz = jnp.where(dir_ok, dz, 0.0)
        scaled = jnp.maximum(
            _maxabs(dY / (atol + rtol * jnp.abs(Y))), _maxabs(dz / (atol + rtol * jnp.abs(z)))
        )
        # a shifted (continuation) step is small because dt is: trust it once dt is maximal
        small = (~first) & dir_ok & (scaled <= 1.0) & ((~use_ptc) | (dt >= ptc_dt_max))
        f2 = _sumsq(F_loc, F_glob)
        armijo_on = line_search & (~use_ptc) & (~first)

        def trial(lam):
            Yt = jnp.clip(Y + lam * dY, lo, hi)
            zt = z + lam * dz
            (Ft_loc, Ft_glob), jac_t = evaluate(Yt, zt)
            Ft_loc, Ft_glob = Ft_loc.astype(dtype), Ft_glob.astype(dtype)
            finite = _all_finite(Ft_loc, Ft_glob)
            ft2 = jnp.where(finite, _sumsq(Ft_loc, Ft_glob), jnp.inf)
            armijo = ft2 <= (1.0 - 2.0 * _ARMIJO_C * lam) * f2
            ok = first | (finite & ((~armijo_on) | armijo | small))
            return Yt, zt, Ft_loc, Ft_glob, jac_t, finite, ok

        # a do-while (the first pass tries lam = 1): ONE trial evaluation in the program
        def ls_cond(c):
            lam, *_, ok, started = c
            return (~started) | (line_search & (~ok) & (0.5 * lam >= min_step))

        def ls_body(c):
            lam = 0.5 * c[0]
            return (lam, *trial(lam), jnp.asarray(True))

        ls0 = (jnp.asarray(2.0, dtype), Y, z, F_loc, F_glob, jac, jnp.asarray(False),
               jnp.asarray(False), jnp.asarray(False))
        lam, Yt, zt, Ft_loc, Ft_glob, jac_t, finite, ok, _ = jax.lax.while_loop(
            ls_cond, ls_body, ls0)
        fnew = _maxabs(Ft_loc, Ft_glob)
        # the first pass: the initial point, its residual norm and the tolerance
        ftol = jnp.where(first, atol + rtol * fnew, ftol)
        accept = dir_ok & ok & (finite | ~first)
        fnew = jnp.where(accept, fnew, fnorm)
        keep = lambda new, old: jnp.where(accept, new, old)  # noqa: E731
        Y, z, F_loc, F_glob = keep(Yt, Y), keep(zt, z), keep(Ft_loc, F_loc), keep(Ft_glob, F_glob)
        if structured:
            jac = jax.tree.map(keep, jac_t, jac)
        elif krylov:  # a rejected trial ends the loop: its linearisation is never used
            jac = jac_t
        step = step + (accept & ~first).astype(step.dtype)
        history = jnp.where(accept | first, history.at[step].set(fnew), history)
        converged = accept & jnp.where(first, fnew <= atol, (fnew <= ftol) | small)
        fail_code = RESULTS.where(
            (~dir_ok) | ((~finite) & (first | ~line_search)), RESULTS.nonfinite,
            RESULTS.line_search_failed,
        )
        result = RESULTS.where(accept, RESULTS.successful, fail_code)
        done = converged | (~accept)
        if krylov:
            lu, its, nref, lin_ok, last_its = kinfo
            newton_phase = (~use_ptc) | (dt >= ptc_dt_max)
            stalled = accept & newton_phase & (fnew > kopts["stall_ratio"] * fnorm) & ~first
            refresh = ((last_its > kopts["refresh_iterations"]) | (~lin_ok) | stalled
                       | (~accept) | (first & refresh_first))
            lin = dict(lu=lu, refresh=refresh, iters=lin["iters"] + its,
                       refreshes=lin["refreshes"] + nref)
        else:
            lin = dict(lin, refreshes=lin["refreshes"] + (~first).astype(jnp.int32))
        dt_ser = jnp.minimum(dt * fnorm / jnp.maximum(fnew, jnp.finfo(dtype).tiny), ptc_dt_max)
        dt = jnp.where(accept & ~first, dt_ser, dt)
        return (Y, z, F_loc, F_glob, jac, fnew, ftol, step, jnp.asarray(False), result, done,
                history, dt, lin)

    (Y, z, F_loc, F_glob, jac, fnorm, _ftol, step, _first, result, done, history, _dt,
     lin) = jax.lax.while_loop(cond, body, init)
    result = RESULTS.where(done, result, RESULTS.max_steps_reached)
    return NewtonSolution(Y=Y, z=z, result=result, steps=step, residual_norm=fnorm,
                          residual_history=history, linear_iterations=lin["iters"],
                          jacobian_refreshes=lin["refreshes"],
                          jacobian=jac if structured else None)


def solve_structured(
    fn: Callable[[Array, Array, Any], tuple[Array, Array]],
    Y0: Float[Array, "n m"],
    z0: Float[Array, " k"],
    args: Any = None,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 50,
    line_search: bool = True,
    lower: Float[Array, "..."] | None = None,
    upper: Float[Array, "..."] | None = None,
    throw: bool = False,
    min_step: float = 2.0**-30,
    ptc_dt0: float | None = None,
    ptc_dt_max: float = 1e12,
    ptc_mask: Float[Array, "..."] | None = None,
    linear_solver: Literal["structured", "krylov", "dense"] = "structured",
    pattern: BlockPattern | None = None,
    krylov_rtol: float = 1e-4,
    krylov_restart: int = 20,
    krylov_max_restarts: int = 2,
    refresh_iterations: int = 8,
    stall_ratio: float = 0.5,
    preconditioner: BorderedLU | None = None,
    refresh_first: bool | Array | None = None,
    step_limit: int | Array | None = None,
) -> NewtonSolution:
    r"""Solve ``fn(Y, z, args) = (0, 0)`` by damped Newton with structured direct linear algebra.

    Parameters
    ----------
    fn : callable
        ``fn(Y, z, args) -> (F_loc, F_glob)``; ``F_loc[i]`` depends on cells ``i-1, i, i+1`` of
        ``Y`` and on ``z``; ``F_glob`` on anything (see ``structured_jacobian``).
    Y0, z0 : Array
        Initial guess, shapes ``(n, m)`` and ``(k,)``.
    args : pytree
        Parameters passed to ``fn`` (may be batched with ``jax.vmap``).
    rtol, atol : float
        Tolerances of the scaled max-norm tests (module docstring).
    max_steps : int
        Maximum number of accepted Newton steps (static: the length of
        ``residual_history``).
    line_search : bool
        Backtracking (Armijo, halving) line search on :math:`\|F\|_2^2`; if False, full steps
        are taken and a non-finite trial stops the solve with ``RESULTS.nonfinite``.
    lower, upper : Array or None
        Optional box on ``Y``, broadcast to ``(n, m)`` (per field: shape ``(m,)``); iterates are
        projected onto it.
    throw : bool
        Raise (at run time, also under ``jit``) if the result is not successful.
    min_step : float
        Smallest line-search step length before ``RESULTS.line_search_failed``.
    ptc_dt0, ptc_dt_max, ptc_mask : optional
        Pseudo-transient continuation: initial and maximum pseudo time step, and a 0/1 mask
        (broadcast to ``(n, m)``) of the local equations that get the ``1/dt`` shift (e.g. 0
        on algebraic ghost-cell equations). Off when ``ptc_dt0`` is None.
    linear_solver : {"structured", "krylov", "dense"}
        Direct block factorisation every step, Newton–Krylov with the lagged factorisation as
        preconditioner, or ``jax.jacfwd`` + ``jnp.linalg.solve`` (module docstring).
    pattern : BlockPattern, optional
        Sparsity of the Jacobian blocks (fewer JVPs per assembly; default dense blocks).
    krylov_rtol, krylov_restart, krylov_max_restarts : optional
        GMRES forcing term, Krylov dimension per cycle and number of cycles ("krylov").
    refresh_iterations, stall_ratio : optional
        Refactorise the preconditioner after a step that needed more GMRES iterations than
        this, or (after the pseudo-time phase) whose residual fell by less than this factor.
    preconditioner : BorderedLU, optional
        ``"krylov"`` only: a factorisation of (an approximation of) the Jacobian to start
        with, e.g. :func:`~gasgrain.solver.block_tridiagonal.factor_bordered` of the exact
        Jacobian at a converged neighbour; its shapes must be those of ``Y0, z0``.
    step_limit : int or int Array, optional
        A lower cap on the accepted steps that may be traced (one compiled program serves
        every value; e.g. a bold first attempt that should give up early). Default
        ``max_steps``; values above it are ``max_steps``.
    refresh_first : bool or bool Array, optional
        Assemble and factorise at ``Y0`` before the first GMRES (may be traced, so one
        compiled program serves both). Default: True without ``preconditioner`` (then it
        must be True), False with one.

    Returns
    -------
    NewtonSolution
        With the last finite iterate whatever the outcome.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> fn = lambda Y, z, a: (Y**2 - a, z - 1.0)
    >>> sol = solve_structured(fn, jnp.ones((4, 1)), jnp.zeros(1), 2.0)
    >>> bool(sol.result == RESULTS.successful), round(float(sol.Y[0, 0]), 6)
    (True, 1.414214)
    """
    if linear_solver not in ("structured", "krylov", "dense"):
        raise ValueError(
            f"linear_solver must be 'structured', 'krylov' or 'dense', got {linear_solver!r}")
    if jnp.ndim(Y0) != 2 or jnp.ndim(z0) != 1:
        raise ValueError(
            f"Y0 must have shape (n, m) and z0 shape (k,), got {jnp.shape(Y0)}, {jnp.shape(z0)}"
        )
    if preconditioner is not None and linear_solver != "krylov":
        raise ValueError("a preconditioner is used only by linear_solver='krylov'")
    if refresh_first is None:
        refresh_first = preconditioner is None
    elif preconditioner is None and not (isinstance(refresh_first, bool) and refresh_first):
        raise ValueError("refresh_first must be True when no preconditioner is given")
    dtype = jnp.result_type(Y0, z0, float)
    Y0 = jnp.asarray(Y0, dtype)
    z0 = jnp.asarray(z0, dtype)
    shape = Y0.shape

    def arr(x, default=None):
        return jnp.broadcast_to(jnp.asarray(default if x is None else x, dtype), shape)

    opts = dict(
        rtol=jnp.asarray(rtol, dtype), atol=jnp.asarray(atol, dtype),
        min_step=jnp.asarray(min_step, dtype), line_search=jnp.asarray(line_search, bool),
        lower=arr(lower, -jnp.inf), upper=arr(upper, jnp.inf),
        use_ptc=jnp.asarray(ptc_dt0 is not None),
        ptc_dt0=jnp.asarray(jnp.inf if ptc_dt0 is None else ptc_dt0, dtype),
        ptc_dt_max=jnp.asarray(ptc_dt_max, dtype), ptc_mask=arr(ptc_mask, 1.0),
        refresh_first=jnp.asarray(refresh_first, bool),
        step_limit=jnp.asarray(max_steps if step_limit is None else step_limit, jnp.int32),
    )
    kopts = dict(
        rtol=jnp.asarray(krylov_rtol, dtype), restart=int(krylov_restart),
        max_restarts=int(krylov_max_restarts), refresh_iterations=jnp.asarray(refresh_iterations),
        stall_ratio=jnp.asarray(stall_ratio, dtype),
    )
    lu_init = None
    if preconditioner is not None:
        n, m = shape
        want = BorderedLU.zeros(n, m, z0.shape[0], dtype)
        if jax.tree.map(jnp.shape, preconditioner) != jax.tree.map(jnp.shape, want):
            raise ValueError("preconditioner shapes do not match Y0, z0")
        lu_init = jax.tree.map(lambda a, w: jnp.asarray(a, w.dtype), preconditioner, want)
    sol = _solve(fn, Y0, z0, args, opts, int(max_steps), linear_solver, pattern, kopts,
                 lu_init)
    if throw:
        Y = sol.result.error_if(sol.Y, sol.result != RESULTS.successful)
        sol = eqx.tree_at(lambda s: s.Y, sol, Y)
    return sol
