"""Block-Thomas and bordered (Schur complement) solves against jnp.linalg.solve."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.solver import (
    BorderedBlockTridiagonal,
    factor_block_tridiagonal,
    factor_bordered,
    factor_bordered_solve,
    solve_bordered,
)


def _matrix(rng, n, m, k, dominant):
    lower = rng.normal(size=(n - 1, m, m))
    upper = rng.normal(size=(n - 1, m, m))
    diag = rng.normal(size=(n, m, m))
    if dominant:  # strictly block diagonally dominant
        diag = diag + 4.0 * m * np.eye(m)
    return BorderedBlockTridiagonal(
        lower=jnp.asarray(lower), diag=jnp.asarray(diag), upper=jnp.asarray(upper),
        col=jnp.asarray(rng.normal(size=(n, m, k))), row=jnp.asarray(rng.normal(size=(k, n, m))),
        corner=jnp.asarray(rng.normal(size=(k, k)) + 3.0 * np.eye(k)))


def _pivoting_matrix(n):
    """Not diagonally dominant, every diagonal block has a zero (1,1) entry, so the block LU
    needs the partial pivoting inside the blocks; an orthogonal-like, well-conditioned matrix."""
    rot = np.array([[0.0, 1.0], [1.0, 0.3]])
    diag = np.broadcast_to(rot, (n, 2, 2)).copy()
    off = 0.25 * np.array([[1.0, -1.0], [0.5, 0.5]])
    k = 1
    return BorderedBlockTridiagonal(
        lower=jnp.asarray(np.broadcast_to(off, (n - 1, 2, 2)).copy()), diag=jnp.asarray(diag),
        upper=jnp.asarray(np.broadcast_to(off.T, (n - 1, 2, 2)).copy()),
        col=jnp.full((n, 2, k), 0.1), row=jnp.full((k, n, 2), 1.0 / n), corner=jnp.ones((k, k)))


# few distinct shapes, so that few programs are compiled; (17, 2, 1) is shared by several tests
CASES = [(1, 2, 1, True), (16, 4, 2, True), (17, 2, 1, True), (17, 2, 1, False), (10, 3, 0, False)]


@jax.jit
def _solve_both(J, b, g):
    return solve_bordered(J, b, g), factor_bordered(J).solve_transpose(b, g), J.to_dense()


@pytest.mark.parametrize("n,m,k,dominant", CASES)
def test_bordered_solve_matches_dense(n, m, k, dominant):
    rng = np.random.default_rng(100 * n + 10 * m + k)
    J = _matrix(rng, n, m, k, dominant)
    b = rng.normal(size=(n, m))
    g = rng.normal(size=(k,))
    (x, z), (xT, zT), D = _solve_both(J, jnp.asarray(b), jnp.asarray(g))
    D = np.asarray(D)
    cond = np.linalg.cond(D)
    assert cond < 1e5  # the non-dominant cases are still well conditioned
    if not dominant:
        blocks = np.asarray(J.diag)
        offs = (np.abs(np.asarray(J.lower)).sum(-1).sum(0)
                + np.abs(np.asarray(J.upper)).sum(-1).sum(0))
        assert np.any(np.abs(np.einsum("iaa->ia", blocks)).ravel() < offs.ravel().max())
    rhs = np.concatenate([b.ravel(), g])
    ref = np.linalg.solve(D, rhs)
    tol = 1e-13 * cond * np.abs(ref).max()
    np.testing.assert_allclose(np.concatenate([np.ravel(x), z]), ref, rtol=0, atol=tol)
    refT = np.linalg.solve(D.T, rhs)
    np.testing.assert_allclose(np.concatenate([np.ravel(xT), zT]), refT, rtol=0, atol=tol)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_factor_and_solve_many_columns(k):
    """factor_bordered_solve: r columns against the dense solve, and factors that solve like
    factor_bordered's (they are reused as a preconditioner)."""
    rng = np.random.default_rng(40 + k)
    n, m, r = 9, 4, 5
    J = _matrix(rng, n, m, k, True)
    B, G = rng.normal(size=(n, m, r)), rng.normal(size=(k, r))
    lu, X, Z = factor_bordered_solve(J, jnp.asarray(B), jnp.asarray(G))
    assert X.shape == (n, m, r) and Z.shape == (k, r)
    ref = np.linalg.solve(np.asarray(J.to_dense()),
                          np.concatenate([B.reshape(n * m, r), G], axis=0))
    np.testing.assert_allclose(np.concatenate([np.reshape(X, (n * m, r)), Z]), ref,
                               rtol=0, atol=1e-12 * np.abs(ref).max())
    b, g = rng.normal(size=(n, m)), rng.normal(size=(k,))
    for a, c in zip(lu.solve(jnp.asarray(b), jnp.asarray(g)),
                    factor_bordered(J).solve(jnp.asarray(b), jnp.asarray(g))):
        np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-14)


def test_within_block_pivoting():
    n = 17
    J = _pivoting_matrix(n)
    rng = np.random.default_rng(n)
    b, g = rng.normal(size=(n, 2)), rng.normal(size=(1,))
    (x, z), (xT, zT), D = _solve_both(J, jnp.asarray(b), jnp.asarray(g))
    D = np.asarray(D)
    assert np.linalg.cond(D) < 100
    ref = np.linalg.solve(D, np.concatenate([b.ravel(), g]))
    np.testing.assert_allclose(np.concatenate([np.ravel(x), z]), ref, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([np.ravel(xT), zT]),
                               np.linalg.solve(D.T, np.concatenate([b.ravel(), g])), atol=1e-12)


def test_tridiagonal_multiple_rhs_and_transpose():
    rng = np.random.default_rng(5)
    n, m, r = 13, 3, 4
    J = _matrix(rng, n, m, 1, False)
    A = np.asarray(J.to_dense())[: n * m, : n * m]
    lu = factor_block_tridiagonal(J.lower, J.diag, J.upper)
    B = rng.normal(size=(n, m, r))
    X = lu.solve(jnp.asarray(B))
    Bf = B.reshape(n * m, r)
    np.testing.assert_allclose(np.reshape(X, (n * m, r)), np.linalg.solve(A, Bf), atol=1e-11)
    XT = lu.solve_transpose(jnp.asarray(B))
    np.testing.assert_allclose(np.reshape(XT, (n * m, r)), np.linalg.solve(A.T, Bf), atol=1e-11)
    with pytest.raises(ValueError):
        lu.solve(jnp.ones((n, m + 1)))


def test_singular_gives_nonfinite_not_error():
    n, m = 17, 2
    J = _matrix(np.random.default_rng(0), n, m, 1, True)
    J = BorderedBlockTridiagonal(lower=0 * J.lower, diag=J.diag.at[2].set(0.0), upper=0 * J.upper,
                                 col=J.col, row=J.row, corner=J.corner)
    (x, z), _, _ = _solve_both(J, jnp.ones((n, m)), jnp.ones(1))
    assert not bool(jnp.all(jnp.isfinite(x)))


def test_jit_vmap_equivalence():
    rng = np.random.default_rng(11)
    n, m, k = 17, 2, 1
    Js = [_matrix(rng, n, m, k, True) for _ in range(3)]
    Jb = jax.tree.map(lambda *xs: jnp.stack(xs), *Js)
    b = jnp.asarray(rng.normal(size=(3, n, m)))
    g = jnp.asarray(rng.normal(size=(3, k)))
    xv, zv = jax.vmap(solve_bordered)(Jb, b, g)
    xj, zj = jax.jit(jax.vmap(lambda J, b, g: factor_bordered(J).solve_transpose(b, g)))(Jb, b, g)
    for i, J in enumerate(Js):
        (x, z), (xT, zT), _ = _solve_both(J, b[i], g[i])
        np.testing.assert_allclose(xv[i], x, atol=1e-14)
        np.testing.assert_allclose(zv[i], z, atol=1e-14)
        np.testing.assert_allclose(xj[i], xT, atol=1e-14)
        np.testing.assert_allclose(zj[i], zT, atol=1e-14)


@pytest.fixture
def small_block_path():
    """The opt-in small-block path (explicit inverses, prefix-scan solves)."""
    from gasgrain.solver import block_tridiagonal as bt

    saved = bt.SMALL_BLOCK
    jax.clear_caches()
    bt.SMALL_BLOCK = 8
    yield
    bt.SMALL_BLOCK = saved
    jax.clear_caches()


@pytest.mark.parametrize("n,m,k,dominant", CASES)
def test_small_block_path_matches_dense(small_block_path, n, m, k, dominant):
    from gasgrain.solver import BlockTridiagonalInverse

    rng = np.random.default_rng(7 * n + m + k)
    J = _matrix(rng, n, m, k, dominant)
    assert isinstance(factor_bordered(J).tri, BlockTridiagonalInverse)
    b, g = rng.normal(size=(n, m)), rng.normal(size=(k,))
    (x, z), (xT, zT), D = jax.jit(lambda J, b, g: (solve_bordered(J, b, g),
                                                   factor_bordered(J).solve_transpose(b, g),
                                                   J.to_dense()))(J, jnp.asarray(b),
                                                                  jnp.asarray(g))
    D = np.asarray(D)
    cond = np.linalg.cond(D)
    rhs = np.concatenate([b.ravel(), g])
    ref, refT = np.linalg.solve(D, rhs), np.linalg.solve(D.T, rhs)
    tol = 1e-13 * cond * np.abs(ref).max()
    np.testing.assert_allclose(np.concatenate([np.ravel(x), z]), ref, rtol=0, atol=tol)
    np.testing.assert_allclose(np.concatenate([np.ravel(xT), zT]), refT, rtol=0,
                               atol=1e-13 * cond * np.abs(refT).max())


def test_small_block_path_pivots_and_flags_singular(small_block_path):
    n = 17
    J = _pivoting_matrix(n)  # zero (1,1) entry in every diagonal block: needs the pivoting
    rng = np.random.default_rng(n)
    b, g = rng.normal(size=(n, 2)), rng.normal(size=(1,))
    x, z = solve_bordered(J, jnp.asarray(b), jnp.asarray(g))
    D = np.asarray(J.to_dense())
    np.testing.assert_allclose(np.concatenate([np.ravel(x), z]),
                               np.linalg.solve(D, np.concatenate([b.ravel(), g])), atol=1e-12)
    S = _matrix(np.random.default_rng(0), n, 2, 1, True)
    S = BorderedBlockTridiagonal(lower=0 * S.lower, diag=S.diag.at[2].set(0.0),
                                 upper=0 * S.upper, col=S.col, row=S.row, corner=S.corner)
    x, _ = solve_bordered(S, jnp.ones((n, 2)), jnp.ones(1))
    assert not bool(jnp.all(jnp.isfinite(x)))
