"""Structured Jacobian assembly == jax.jacfwd; matrix storage identities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gasgrain.solver as gs
from gasgrain.solver import BorderedBlockTridiagonal, structured_jacobian

from ._problems import arctan_problem, bvp, bvp_args, bvp_guess


def _dense_jacobian(fn, Y, z, args):
    n, m = Y.shape

    def flat(v):
        F_loc, F_glob = fn(v[: n * m].reshape(n, m), v[n * m :], args)
        return jnp.concatenate([F_loc.ravel(), F_glob])

    return jax.jit(jax.jacfwd(flat))(jnp.concatenate([Y.ravel(), z]))


def _generic(Y, z, args):
    """A generic 3-point-stencil residual, m = 3, k = 2, every block dense and distinct."""
    W0, W1, W2, Wz, R = args
    Yp = jnp.concatenate([Y[1:], jnp.zeros_like(Y[:1])])
    Ym = jnp.concatenate([jnp.zeros_like(Y[:1]), Y[:-1]])
    idx = jnp.arange(Y.shape[0], dtype=Y.dtype)[:, None]
    F_loc = (jnp.tanh(Y @ W0) * (1.0 + idx) + jnp.sin(Ym @ W1) + (Yp**2) @ W2
             + jnp.cos(Y[:, :1] * z[None, :]) @ Wz)
    F_glob = (jnp.exp(-jnp.sum(R * Y[None], axis=(1, 2)) / Y.size) * z
              + jnp.sum(Y**3) * jnp.array([1.0, -2.0]))
    return F_loc, F_glob


def _generic_args(rng, m=3, k=2, n=8):
    shapes = [(m, m), (m, m), (m, m), (k, m), (k, n, m)]
    return tuple(jnp.asarray(rng.normal(size=s)) for s in shapes)


@pytest.mark.parametrize("n", [1, 2, 7])
def test_generic_assembly_matches_jacfwd(n):
    rng = np.random.default_rng(n)
    args = _generic_args(rng, n=n)
    Y = jnp.asarray(rng.normal(size=(n, 3)))
    z = jnp.asarray(rng.normal(size=(2,)))
    J = structured_jacobian(_generic, Y, z, args)
    assert J.lower.shape == (n - 1, 3, 3) and J.col.shape == (n, 3, 2) and J.row.shape == (2, n, 3)
    ref = _dense_jacobian(_generic, Y, z, args)
    np.testing.assert_allclose(J.to_dense(), ref, rtol=0, atol=1e-12)


def _generic_rows(Y, z, args):
    """The global rows of :func:`_generic` alone (no dense local rows)."""
    return jnp.zeros((Y.shape[0], 0), Y.dtype), _generic(Y, z, args)[1]


def test_structured_residual_assembles_the_global_rows_from_its_rows():
    """A StructuredResidual's R is the transpose of its ``rows`` (not of the whole residual):
    equal to jax.jacfwd when the rows are right, and visibly wrong when they are not."""
    rng = np.random.default_rng(5)
    n = 7
    args = _generic_args(rng, n=n)
    Y = jnp.asarray(rng.normal(size=(n, 3)))
    z = jnp.asarray(rng.normal(size=(2,)))
    ref = _dense_jacobian(_generic, Y, z, args)
    fn = gs.StructuredResidual(_generic, _generic_rows)
    (F_loc, F_glob), J = gs.value_and_structured_jacobian(fn, Y, z, args)
    np.testing.assert_allclose(J.to_dense(), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(F_glob, _generic(Y, z, args)[1], rtol=1e-14, atol=0)
    # the rows are what the assembly differentiates: doubled rows give a doubled R only
    wrong = gs.StructuredResidual(
        _generic, lambda Y_, z_, a: jax.tree.map(lambda t: 2.0 * t, _generic_rows(Y_, z_, a)))
    J2 = structured_jacobian(wrong, Y, z, args)
    np.testing.assert_allclose(J2.row, 2.0 * J.row, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(J2.diag, J.diag)
    np.testing.assert_array_equal(J2.corner, J.corner)


def test_bvp_assembly_matches_jacfwd_and_value():
    n = 11
    Y0, z0 = bvp_guess(n)
    Y = Y0 + 0.3 * jnp.sin(jnp.arange(2.0 * n)).reshape(n, 2)
    z = z0 + 0.7
    args = bvp_args()
    (F_loc, F_glob), J = gs.value_and_structured_jacobian(bvp, Y, z, args)
    ref_loc, ref_glob = bvp(Y, z, args)
    np.testing.assert_allclose(F_loc, ref_loc, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(F_glob, ref_glob, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(J.to_dense(), _dense_jacobian(bvp, Y, z, args), rtol=0, atol=1e-12)
    # the z column enters every interior equation: dF_u/dz = -h, dF_v/dz = -h/2
    h = 1.0 / (n - 2)
    expected = jnp.broadcast_to(jnp.array([-h, -h / 2]), (n - 2, 2))
    np.testing.assert_allclose(J.col[1:-1, :, 0], expected)


def test_no_global_unknowns_and_jit_vmap():
    rng = np.random.default_rng(3)
    n = 6
    Y = jnp.asarray(rng.normal(size=(n, 2)))
    args = dict(s=jnp.asarray(0.2), eps=jnp.asarray(0.3))

    def fn(Y, z, a):
        return arctan_problem(Y, jnp.zeros(1), a)[0], jnp.zeros((0,))

    J = structured_jacobian(fn, Y, jnp.zeros((0,)), args)
    assert J.corner.shape == (0, 0)
    ref = _dense_jacobian(fn, Y, jnp.zeros((0,)), args)
    np.testing.assert_allclose(J.to_dense(), ref, atol=1e-14)
    # vmap over args (inside the function's own jit) gives the same blocks as separate calls
    s = jnp.array([0.2, -0.4])
    Jv = jax.vmap(
        lambda s_: structured_jacobian(arctan_problem, Y, jnp.ones(1), {**args, "s": s_})
    )(s)
    for i in range(2):
        Je = structured_jacobian(arctan_problem, Y, jnp.ones(1), {**args, "s": s[i]})
        for a, c in zip(jax.tree.leaves(Jv), jax.tree.leaves(Je)):
            np.testing.assert_allclose(a[i], c, atol=1e-15)


def _random_matrix(rng, n, m, k):
    return BorderedBlockTridiagonal(
        lower=jnp.asarray(rng.normal(size=(n - 1, m, m))),
        diag=jnp.asarray(rng.normal(size=(n, m, m))),
        upper=jnp.asarray(rng.normal(size=(n - 1, m, m))),
        col=jnp.asarray(rng.normal(size=(n, m, k))),
        row=jnp.asarray(rng.normal(size=(k, n, m))), corner=jnp.asarray(rng.normal(size=(k, k))))


@jax.jit
def _storage_ops(J, V, w):
    return (J.to_dense(), J.mv(V, w), J.transpose_mv(V, w), J.transpose().to_dense(),
            J.add_to_diagonal(jnp.arange(J.diag.shape[-1], dtype=float)).to_dense())


def test_matvec_transpose_identities():
    rng = np.random.default_rng(7)
    n, m, k = 9, 3, 2
    J = _random_matrix(rng, n, m, k)
    V = jnp.asarray(rng.normal(size=(n, m)))
    w = jnp.asarray(rng.normal(size=(k,)))
    D, (a, b), (aT, bT), DT, shifted = _storage_ops(J, V, w)
    D = np.asarray(D)
    # to_dense places the blocks where the docstring says
    assert D[2 * m + 1, 1 * m + 2] == J.lower[1][1, 2]
    assert D[1 * m + 1, 2 * m + 0] == J.upper[1][1, 0]
    x = np.concatenate([np.ravel(V), w])
    np.testing.assert_allclose(np.concatenate([np.ravel(a), b]), D @ x, atol=1e-13)
    np.testing.assert_allclose(np.concatenate([np.ravel(aT), bT]), D.T @ x, atol=1e-13)
    np.testing.assert_array_equal(DT, D.T)
    np.testing.assert_allclose(np.asarray(shifted) - D,
                               np.diag(np.r_[np.tile(np.arange(m), n), np.zeros(k)]), atol=0)


def test_public_all_resolves():
    for name in gs.__all__:
        assert getattr(gs, name) is not None
