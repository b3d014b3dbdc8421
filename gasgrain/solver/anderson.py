r"""Chord iteration with Anderson acceleration, preconditioned by a given factorisation.

For ``fn(Y, z, args) = 0`` near a root whose Jacobian is close to a known one, e.g. the next
member of a parameter sweep with the exact factorisation :math:`M` at the previous member's
root (:func:`~gasgrain.solver.block_tridiagonal.factor_bordered`), the chord map

.. math::
    g(x) = x - M^{-1} F(x)

is a contraction with rate :math:`\|I - M^{-1}J\|` near the root (the chord method; Kelley
1995, *Iterative Methods for Linear and Nonlinear Equations*, SIAM, ch. 5). Anderson
acceleration of depth ``d`` (Anderson 1965, J. ACM 12, 547; the "type II" form of Walker & Ni
2011, SIAM J. Numer. Anal. 49, 1715, §2; the least-squares problem by regularised normal
equations, :func:`_mixing_weights`) mixes the last ``d`` iterates: with the residuals of the
fixed-point map :math:`r_k = g(x_k) - x_k = -M^{-1}F(x_k)` and the differences
:math:`\Delta X = [x_{j+1} - x_j]`, :math:`\Delta R = [r_{j+1} - r_j]` over the last ``d``
steps,

.. math::
    \gamma_k = \arg\min_\gamma \|r_k - \Delta R\,\gamma\|_2,\qquad
    x_{k+1} = x_k + r_k - (\Delta X + \Delta R)\,\gamma_k .

On a linear problem, without truncation of the history, this is equivalent to GMRES on the
preconditioned system (Walker & Ni 2011, §2), yet it needs no Jacobian-vector product and no
linearisation: each iteration costs one residual and one solve with ``M``. Newton-Krylov
(:mod:`.newton`) does a ``jax.linearize`` (a residual and its partials) per step and a JVP per
Krylov iteration; on the 2D cell's sweeps the chord iterations to the tolerance cost about half
of the Newton-Krylov steps from the same start (``benchmarks/results/inference_2d.md``). Far
from the root, or with a poor ``M``, the iteration contracts slowly: with ``max_refreshes``
it then replaces ``M`` by the exact Jacobian at its best iterate (a lagged Jacobian, as in
Shamanskii's method, Kelley 1995, ch. 5); if that does not help either it stops early with its
best iterate, from which the caller falls back to Newton.

Stopping (the scaled max-norm test of :mod:`.newton`): converged when
:math:`\|F\|_\infty \le \mathrm{atol} + \mathrm{rtol}\,\|F(x_0)\|_\infty`; given up when the
residual is non-finite, when it exceeds ``diverge`` times the best one so far, when the best
one has not fallen by ``stall_ratio`` within ``patience`` iterations, or after
``max_steps`` iterations. The result is the best iterate seen (smallest
:math:`\|F\|_\infty`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._jit import filter_jit
from .block_tridiagonal import BorderedLU, factor_bordered
from .newton import RESULTS, NewtonSolution
from .structured_jacobian import BlockPattern, structured_jacobian, trace_residual


__all__ = ["solve_chord"]


def _mixing_weights(dR, r):
    r""":math:`\arg\min_\gamma \|r - \Delta R\,\gamma\|_2` by the normal equations of the
    ``d`` columns, equilibrated (unit diagonal) and with a relative Tikhonov term of 1e-10:
    a ``d x d`` solve instead of an SVD of the tall ``N x d`` matrix (which took 0.13 ms of an
    iteration's 2.3 ms on the 2D cell, 64 x 16). Columns not filled yet (zero) get zero
    weight; nearly dependent ones a bounded weight (the regularisation: the normal equations
    square the condition number that an SVD would see, so a nearly collinear history gives a
    poorer mixing step, which the stall and divergence tests of :func:`solve_chord` catch)."""
    A = dR.T @ dR
    b = dR.T @ r
    d = jnp.sqrt(jnp.diagonal(A))
    s = jnp.where(d > 0, 1.0 / jnp.where(d > 0, d, 1.0), 0.0)
    As = A * s[:, None] * s[None, :] + 1e-10 * jnp.eye(A.shape[0], dtype=A.dtype)
    return s * jnp.linalg.solve(As, s * b)


@filter_jit
def _solve(fn, Y0, z0, args, lu, opts, max_steps, depth, pattern, max_refreshes):
    fn = trace_residual(fn)
    n, m = Y0.shape
    nm = n * m
    dtype = Y0.dtype

    def split(v):
        return v[:nm].reshape(n, m), v[nm:]

    def flat(a, b):
        return jnp.concatenate([a.ravel(), b])

    def residual(x):
        F = flat(*fn(*split(x), args))
        fnorm = jnp.max(jnp.abs(F))
        return F, jnp.where(jnp.isfinite(fnorm), fnorm, jnp.inf)

    def step(lu, F):  # the chord step -M^{-1} F (zero where not finite)
        r = -flat(*lu.solve(*split(F)))
        return jnp.where(jnp.isfinite(r), r, 0.0)

    x0 = flat(Y0, z0)
    F0, f0 = residual(x0)
    ftol = opts["atol"] + opts["rtol"] * f0
    history = jnp.full((max_steps + 1,), jnp.nan, dtype).at[0].set(f0)
    zeros = jnp.zeros((x0.shape[0], depth), dtype)
    init = dict(x=x0, r=step(lu, F0), dX=zeros, dR=zeros, lu=lu, k=jnp.array(0),
                nref=jnp.array(0), bx=x0, bF=F0, bf=f0, bk=jnp.array(0), f=f0,
                history=history, done=f0 <= ftol, failed=~jnp.isfinite(f0))

    def cond(c):
        return (~c["done"]) & (~c["failed"]) & (c["k"] < max_steps)

    def body(c):
        x, r, dX, dR = c["x"], c["r"], c["dX"], c["dR"]
        if depth:
            gamma = _mixing_weights(dR, r)
            x_new = x + r - (dX + dR) @ gamma
        else:  # the plain chord iteration
            x_new = x + r
        F_new, f_new = residual(x_new)
        done = f_new <= ftol
        # the next chord step, not needed once converged
        r_new = jax.lax.cond(done, lambda: jnp.zeros_like(r), lambda: step(c["lu"], F_new))
        k = c["k"] + 1
        if depth:
            dX = jnp.concatenate([dX[:, 1:], (x_new - x)[:, None]], axis=1)
            dR = jnp.concatenate([dR[:, 1:], (r_new - r)[:, None]], axis=1)
        better = f_new < c["bf"]
        bk = jnp.where(f_new < opts["stall_ratio"] * c["bf"], k, c["bk"])
        bx, bF = jnp.where(better, x_new, c["bx"]), jnp.where(better, F_new, c["bF"])
        bf = jnp.where(better, f_new, c["bf"])
        # slow contraction: the factorisation no longer pays; refactorise at the best
        # iterate and restart the history from there (a lagged Jacobian, Shamanskii)
        slow = (~done) & (f_new > opts["refresh_ratio"] * c["f"])
        refresh = slow & (c["nref"] < max_refreshes)

        def refactor(_):
            Yb, zb = split(bx)
            lu_new = factor_bordered(structured_jacobian(fn, Yb, zb, args, pattern))
            return (lu_new, bx, bf, step(lu_new, bF), zeros, zeros)

        def keep(_):
            return (c["lu"], x_new, f_new, r_new, dX, dR)

        if max_refreshes:  # otherwise no assembly is traced
            lu, x_new, f_new, r_new, dX, dR = jax.lax.cond(refresh, refactor, keep, None)
        else:
            lu, x_new, f_new, r_new, dX, dR = keep(None)
        bk = jnp.where(refresh, k, bk)
        failed = (~done) & (~refresh) & (
            (~jnp.isfinite(f_new)) | (f_new > opts["diverge"] * bf)
            | (k - bk >= opts["patience"]))
        return dict(x=x_new, r=r_new, dX=dX, dR=dR, lu=lu, k=k,
                    nref=c["nref"] + refresh.astype(jnp.int32), bx=bx, bF=bF, bf=bf, bk=bk,
                    f=f_new, history=c["history"].at[k].set(f_new), done=done, failed=failed)

    c = jax.lax.while_loop(cond, body, init)
    result = RESULTS.where(c["done"], RESULTS.successful,
                           RESULTS.where(jnp.isfinite(c["bf"]), RESULTS.max_steps_reached,
                                         RESULTS.nonfinite))
    Y, z = split(c["bx"])
    return NewtonSolution(Y=Y, z=z, result=result, steps=c["k"], residual_norm=c["bf"],
                          residual_history=c["history"], linear_iterations=c["k"],
                          jacobian_refreshes=c["nref"])


def solve_chord(
    fn: Callable[[Array, Array, Any], tuple[Array, Array]],
    Y0: Float[Array, "n m"],
    z0: Float[Array, " k"],
    args: Any,
    preconditioner: BorderedLU,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 24,
    depth: int = 4,
    stall_ratio: float = 0.5,
    patience: int = 3,
    diverge: float = 10.0,
    pattern: BlockPattern | None = None,
    max_refreshes: int = 0,
    refresh_ratio: float = 0.3,
) -> NewtonSolution:
    r"""Solve ``fn(Y, z, args) = (0, 0)`` by the chord iteration with ``preconditioner``
    (:math:`M`), Anderson-accelerated (module docstring).

    Parameters
    ----------
    fn, Y0, z0, args
        As :func:`~gasgrain.solver.newton.solve_structured`.
    preconditioner : BorderedLU
        Factors of an approximation :math:`M` of the Jacobian near the root (shapes of
        ``Y0, z0``).
    rtol, atol : float
        Tolerances of the scaled max-norm test (may be traced).
    max_steps : int
        Iterations at most (static: the length of ``residual_history``).
    depth : int
        Anderson depth ``d`` (static; 0 is the plain chord iteration).
    stall_ratio, patience, diverge : float, int, float
        Give up when the best residual has not fallen by ``stall_ratio`` in ``patience``
        iterations, or a residual exceeds ``diverge`` times the best (may be traced).
    pattern, max_refreshes, refresh_ratio : optional
        Up to ``max_refreshes`` times (static), when an iteration reduces the residual by
        less than ``refresh_ratio``, the exact Jacobian (block ``pattern`` as in
        :func:`~gasgrain.solver.structured_jacobian.structured_jacobian`) is assembled and
        factorised at the best iterate, which becomes the new start (Anderson history
        cleared). Default 0: ``M`` is kept, and the program holds no Jacobian assembly.

    Returns
    -------
    NewtonSolution
        The best iterate; ``steps`` = ``linear_iterations`` = iterations (one residual and
        one solve with ``M`` each), ``jacobian_refreshes`` the refactorisations; ``result`` is
        ``RESULTS.max_steps_reached`` when it gave up.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from gasgrain.solver import factor_bordered, structured_jacobian
    >>> fn = lambda Y, z, a: (Y + 0.1 * Y**2 - a, z - 1.0)
    >>> Y0, z0 = jnp.zeros((4, 1)), jnp.zeros(1)
    >>> M = factor_bordered(structured_jacobian(fn, Y0, z0, 0.5))  # exact at Y0 only
    >>> sol = solve_chord(fn, Y0, z0, 0.5, M)
    >>> bool(sol.result == RESULTS.successful), round(float(sol.Y[0, 0]), 6)
    (True, 0.477226)
    """
    if jnp.ndim(Y0) != 2 or jnp.ndim(z0) != 1:
        raise ValueError(
            f"Y0 must have shape (n, m) and z0 shape (k,), got {jnp.shape(Y0)}, {jnp.shape(z0)}"
        )
    dtype = jnp.result_type(Y0, z0, float)
    Y0, z0 = jnp.asarray(Y0, dtype), jnp.asarray(z0, dtype)
    n, m = Y0.shape
    want = BorderedLU.zeros(n, m, z0.shape[0], dtype)
    if jax.tree.map(jnp.shape, preconditioner) != jax.tree.map(jnp.shape, want):
        raise ValueError("preconditioner shapes do not match Y0, z0")
    lu = jax.tree.map(lambda a, w: jnp.asarray(a, w.dtype), preconditioner, want)
    opts = dict(rtol=jnp.asarray(rtol, dtype), atol=jnp.asarray(atol, dtype),
                stall_ratio=jnp.asarray(stall_ratio, dtype),
                patience=jnp.asarray(patience, jnp.int32),
                diverge=jnp.asarray(diverge, dtype))
    opts["refresh_ratio"] = jnp.asarray(refresh_ratio, dtype)
    return _solve(fn, Y0, z0, args, lu, opts, int(max_steps), int(depth), pattern,
                  int(max_refreshes))
