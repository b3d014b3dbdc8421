r"""Implicit differentiation of structured steady states.

For a root :math:`y^*(\theta)` of :math:`F(y, \theta) = 0`, with :math:`y = (Y, z)`, the implicit
function theorem gives the tangent

.. math::

    \dot y = -J^{-1}\,\frac{\partial F}{\partial\theta}\,\dot\theta,\qquad
    J = \frac{\partial F}{\partial y}\Big|_{y^*},

and the cotangent :math:`\bar\theta = -(\partial F/\partial\theta)^T J^{-T}\bar y`
(Griewank & Walther 2008, *Evaluating Derivatives*, 2nd ed., §15.1).
:func:`steady_state` defines the tangent with ``jax.custom_jvp``; the solve is a
``jax.lax.custom_linear_solve`` whose ``solve`` and ``transpose_solve`` use the SAME
factorisation of the bordered block-tridiagonal :math:`J` at :math:`y^*`
(:class:`~gasgrain.solver.block_tridiagonal.BorderedLU`), so JAX obtains reverse mode by
transposing the JVP. The Newton iterations run on ``stop_gradient``-ed inputs and are never
differentiated or unrolled: one Jacobian assembly and one factorisation per derivative
evaluation, whatever the number of Newton steps.

Derivatives are those of the exact root. They are meaningful only where the solve succeeded
(check ``info.result``) and where :math:`J` is nonsingular; the initial guess gets no gradient.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .block_tridiagonal import factor_bordered
from .newton import NewtonSolution, solve_structured
from .structured_jacobian import BorderedBlockTridiagonal, _assemble, rows_linearisation


__all__ = ["steady_state", "implicit_root"]


def implicit_root(
    fn: Callable[[Array, Array, Any], tuple[Array, Array]],
    Y: Float[Array, "n m"],
    z: Float[Array, " k"],
    args: Any,
    pattern: Any = None,
    jacobian: BorderedBlockTridiagonal | None = None,
) -> tuple[Array, Array]:
    r"""Attach implicit derivatives w.r.t. ``args`` to a known root ``(Y, z)`` of ``fn``.

    The value returned is ``(Y, z)`` itself; its JVP is
    :math:`-J^{-1}(\partial F/\partial\,\mathrm{args})\,\dot{\mathrm{args}}` (module
    docstring), and tangents of ``Y`` and ``z`` are ignored. Use it when the root was found by
    other means (e.g. a warm-started continuation); :func:`steady_state` calls it.

    Parameters
    ----------
    fn : callable
        ``fn(Y, z, args) -> (F_loc, F_glob)`` with the stencil of ``structured_jacobian``.
    Y, z : Array
        A root, shapes ``(n, m)`` and ``(k,)``.
    args : pytree
        Parameters; array leaves are differentiated, other leaves are static.
    pattern : BlockPattern, optional
        Sparsity of the Jacobian blocks (:class:`~gasgrain.solver.BlockPattern`).
    jacobian : BorderedBlockTridiagonal, optional
        The Jacobian :math:`\partial F/\partial y` at ``(Y, z)`` if already known (the
        structured Newton solver returns it, ``NewtonSolution.jacobian``); else it is
        assembled here, from the same linearisation of ``fn`` that gives
        :math:`\partial F/\partial\,\mathrm{args}` (one trace of the residual).
    """
    dynamic, static = eqx.partition(args, eqx.is_array)

    def f(Y_, z_, dyn):
        return fn(Y_, z_, eqx.combine(dyn, static))

    @jax.custom_jvp
    def root(Y_, z_, dyn, jac):
        return Y_, z_

    @root.defjvp
    def root_jvp(primals, tangents):
        Y_, z_, dyn, jac = primals
        _, _, ddyn, _ = tangents
        if jac is None:
            n, m = Y_.shape
            (k,) = z_.shape
            _, lin = jax.linearize(f, Y_, z_, dyn)
            zero_dyn = jax.tree.map(jnp.zeros_like, dyn)
            rows_lin = rows_linearisation(fn, Y_, z_, eqx.combine(dyn, static))
            jac = _assemble(lambda t: lin(t[0], t[1], zero_dyn), n, m, k,
                            jnp.result_type(Y_.dtype, z_.dtype), pattern, rows_lin)
            dF_loc, dF_glob = lin(jnp.zeros_like(Y_), jnp.zeros_like(z_), ddyn)
        else:
            _, (dF_loc, dF_glob) = jax.jvp(lambda d: f(Y_, z_, d), (dyn,), (ddyn,))
        lu = factor_bordered(jac)

        # One flat right-hand side: JAX's transpose of custom_linear_solve needs every block
        # of b to depend on the tangent, and -dF_glob is constant when the global equation
        # does not involve the differentiated parameters.
        nm = dF_loc.size
        shape = dF_loc.shape

        def split(v):
            return v[:nm].reshape(shape), v[nm:]

        def flat(a, b):
            return jnp.concatenate([a.ravel(), b])

        def matvec(x):
            return flat(*jac.mv(*split(x)))

        def solve(_matvec, b):
            return flat(*lu.solve(*split(b)))

        def transpose_solve(_vecmat, b):
            return flat(*lu.solve_transpose(*split(b)))

        d = jax.lax.custom_linear_solve(matvec, -flat(dF_loc, dF_glob), solve, transpose_solve)
        dY, dz = split(d)
        return (Y_, z_), (dY.astype(Y_.dtype), dz.astype(z_.dtype))

    if jacobian is not None:
        jacobian = jax.tree.map(jax.lax.stop_gradient, jacobian)
    return root(Y, z, dynamic, jacobian)


def steady_state(
    fn: Callable[[Array, Array, Any], tuple[Array, Array]],
    Y0: Float[Array, "n m"],
    z0: Float[Array, " k"],
    args: Any = None,
    **kwargs: Any,
) -> tuple[tuple[Array, Array], NewtonSolution]:
    r"""Differentiable steady state: ``(Y, z)`` with ``fn(Y, z, args) = 0``.

    Solves with :func:`~gasgrain.solver.newton.solve_structured` and differentiates implicitly
    (module docstring) in forward mode (``jax.jvp``, ``jax.jacfwd``) and reverse mode
    (``jax.grad``, ``jax.vjp``), also under ``jax.vmap`` and ``jax.jit``.

    Parameters
    ----------
    fn : callable
        ``fn(Y, z, args) -> (F_loc, F_glob)``.
    Y0, z0 : Array
        Initial guess (not differentiated).
    args : pytree
        Parameters; array leaves are differentiable.
    **kwargs
        Keyword options of ``solve_structured`` (``rtol``, ``atol``, ``max_steps``,
        ``line_search``, ``lower``, ``upper``, ``throw``, ``ptc_dt0``, ...).

    Returns
    -------
    (Y, z) : tuple of Array
        The steady state, differentiable w.r.t. ``args``.
    info : NewtonSolution
        Solver diagnostics (non-differentiable); check ``info.result``.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> fn = lambda Y, z, a: (Y**2 - a, z - a)
    >>> g = jax.grad(lambda a: steady_state(fn, jnp.ones((3, 1)), jnp.zeros(1), a)[0][0][0, 0])
    >>> round(float(g(4.0)), 12)  # d sqrt(a)/da = 1/(2 sqrt(a))
    0.25
    """
    stop = jax.lax.stop_gradient
    dynamic, static = eqx.partition(args, eqx.is_array)
    args_nodiff = eqx.combine(jax.tree.map(stop, dynamic), static)
    info = solve_structured(fn, stop(jnp.asarray(Y0)), stop(jnp.asarray(z0)), args_nodiff, **kwargs)
    info = jax.tree.map(stop, info)
    Y, z = implicit_root(fn, info.Y, info.z, args, kwargs.get("pattern"), info.jacobian)
    return (Y, z), info
