"""Test problems with the Couette-cell structure (bordered block-tridiagonal Jacobian).

``bvp``: a 1D nonlinear two-field boundary-value problem on ``n`` cells, of which cells 0 and
``n-1`` are ghost cells (Dirichlet values imposed at the boundary faces), in finite-volume form
on [0, 1] with ``h = 1/(n-2)``:

    -(a(u) u')' + c u^3 + kappa (u - v) - z = amp sin(pi x),    a(u) = 1 + alpha u^2,
    -(b(v) v')' + v - beta u^2 - z/2        = 1,                b(v) = 1 + v^2 / 4,

with ``u = uL, v = vL`` at x = 0 and ``u = uR, v = vR`` at x = 1, and one global unknown z (a
Lagrange-type constant) fixed by the mean of u:  F_glob = mean(u) - target.  The operator in
(u, v) is monotone for alpha, c, kappa >= 0, so the root is unique.

``arctan``: F = atan(Y - s) - eps * (discrete Laplacian) + eps z, F_glob = z (a trivial border),
root Y = s, z = 0. Full Newton diverges from |Y - s| > 1.39 (the classic atan example);
damped Newton converges.

Only jnp; no gasgrain physics. Shared by tests/solver and benchmarks/solver_linear_algebra.py.
"""

import jax.numpy as jnp


def bvp_args(**overrides):
    """Parameters of ``bvp`` as float64 scalars (not weakly typed, so that perturbed copies
    reuse the same compiled programs)."""
    args = dict(alpha=0.5, c=2.0, kappa=1.5, beta=0.7, amp=3.0, target=0.4, uL=0.2, uR=-0.1,
                vL=0.5, vR=1.0)
    args.update(overrides)
    return {k: jnp.asarray(v, dtype=jnp.float64) for k, v in args.items()}


def bvp(Y, z, args):
    n = Y.shape[0]
    h = 1.0 / (n - 2)
    u, v = Y[:, 0], Y[:, 1]
    x = (jnp.arange(1, n - 1) - 0.5) * h
    a = 1.0 + args["alpha"] * (0.5 * (u[1:] + u[:-1])) ** 2  # faces 1/2 .. n-3/2
    b = 1.0 + 0.25 * (0.5 * (v[1:] + v[:-1])) ** 2
    flux_u = -a * (u[1:] - u[:-1]) / h
    flux_v = -b * (v[1:] - v[:-1]) / h
    ui, vi = u[1:-1], v[1:-1]
    Fu = (flux_u[1:] - flux_u[:-1]) + h * (
        args["c"] * ui**3 + args["kappa"] * (ui - vi) - z[0] - args["amp"] * jnp.sin(jnp.pi * x)
    )
    Fv = (flux_v[1:] - flux_v[:-1]) + h * (vi - args["beta"] * ui**2 - 0.5 * z[0] - 1.0)
    interior = jnp.stack([Fu, Fv], axis=-1)
    left = 0.5 * (Y[0] + Y[1]) - jnp.stack([args["uL"], args["vL"]])
    right = 0.5 * (Y[-1] + Y[-2]) - jnp.stack([args["uR"], args["vR"]])
    F_loc = jnp.concatenate([left[None], interior, right[None]], axis=0)
    F_glob = jnp.mean(ui, keepdims=True) - args["target"]
    return F_loc, F_glob


def bvp_guess(n):
    return jnp.zeros((n, 2)).at[:, 1].set(0.5), jnp.zeros((1,))


def arctan_problem(Y, z, args):
    s, eps = args["s"], args["eps"]
    lap = -2.0 * Y
    lap = lap.at[1:].add(Y[:-1]).at[:-1].add(Y[1:])
    lap = lap.at[0].add(Y[0]).at[-1].add(Y[-1])  # zero-flux ends: lap(const) = 0
    F_loc = jnp.arctan(Y - s) - eps * lap + eps * z[0]
    F_glob = 1.0 * z
    return F_loc, F_glob
