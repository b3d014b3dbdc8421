r"""Direct solves with block-tridiagonal and bordered block-tridiagonal matrices.

Block LU (block Thomas algorithm)
---------------------------------
For :math:`A` with diagonal blocks :math:`D_i`, sub-diagonal :math:`L_i = A_{i+1,i}` and
super-diagonal :math:`U_i = A_{i,i+1}` (storage of
:class:`~gasgrain.solver.structured_jacobian.BorderedBlockTridiagonal`), the block LU
factorisation :math:`A = \mathcal{L}\,\mathcal{U}` is

.. math::

    \hat D_0 = D_0,\qquad G_i = \hat D_i^{-1} U_i,\qquad
    \hat D_{i+1} = D_{i+1} - L_i G_i,

with :math:`\mathcal{L}` block lower-bidiagonal (diagonal :math:`\hat D_i`, sub-diagonal
:math:`L_i`) and :math:`\mathcal{U}` unit block upper-bidiagonal (super-diagonal :math:`G_i`).
Each :math:`\hat D_i` is factorised by dense LU with partial pivoting
(``jax.scipy.linalg.lu_factor``). Cost :math:`O(n m^3)` to factorise and :math:`O(n m^2 r)`
per solve with ``r`` right-hand sides; the sweeps are ``jax.lax.scan`` loops (Golub & Van Loan,
*Matrix Computations*, 4th ed., §4.5.1). The factors keep each block's row permutation
(computed from the pivots once, after the sweep), so a step of a solve is a gather, two
triangular solves and a product (``lu_solve`` recomputes the permutation on every call: the
2D cell's solve, 66 blocks of 55, went from 1.15 to 0.8 ms). The transposed system
:math:`A^T x = b` reuses the factors: :math:`\mathcal{U}^T w = b`, then
:math:`\mathcal{L}^T x = w` (the transposed triangular solves on each :math:`\hat D_i`).

Small blocks: explicit inverses and log-depth solves (opt-in, ``m <= SMALL_BLOCK``)
------------------------------------------------------------------------------------
The sweeps above are sequential: ``n`` dependent steps, each a few tiny LAPACK calls, so for
the 1D cell's blocks (``m = 3`` or 4) their cost is the loop's per-step overhead, not
arithmetic (alone, at n = 512: factorisation ~1.9 ms, one solve ~2.5 ms on a loaded 2-core
CPU). For small blocks the factorisation keeps :math:`\hat D_i^{-1}` instead of LU factors
(:class:`BlockTridiagonalInverse`; Gauss-Jordan elimination with partial pivoting, unrolled
over the ``m`` columns, no custom calls), and both substitutions become *affine recurrences*,

.. math::

    y_i = \hat D_i^{-1} b_i + Q_i\, y_{i-1},\quad Q_i = -\hat D_i^{-1} L_{i-1};\qquad
    x_i = y_i + Q'_i\, x_{i+1},\quad Q'_i = -G_i,

solved by a parallel prefix scan (``jax.lax.associative_scan``) over the compositions
:math:`(Q_b, c_b)\circ(Q_a, c_a) = (Q_b Q_a,\; c_b + Q_b c_a)` of the maps
:math:`y \mapsto c + Q y`: :math:`O(\log n)` dependent steps of batched small matrix
products (Blelloch 1990, *Prefix sums and their applications*, CMU-CS-90-190, §1.4). The
transposed solve is the same with :math:`Q_i = -G_{i-1}^T` forwards and
:math:`x_i = \hat D_i^{-T} w_i - \hat D_i^{-T} L_i^T x_{i+1}` backwards. The prefix scan
costs :math:`O(n m^3)` per solve instead of :math:`O(n m^2)`, which is why it is used for
small blocks only; the factorisation itself stays a sequential scan (unrolled by
:data:`FACTOR_UNROLL`). Same arithmetic as the block Thomas algorithm up to the order of the
sums; same stability conditions.

Pivoting is within the diagonal blocks only, not across blocks. That is stable for block
diagonally dominant matrices and, in practice, for the well-conditioned Jacobians of
discretised elliptic problems; a matrix whose leading block Schur complements are singular
(e.g. a zero diagonal block coupled only to its neighbours) cannot be factorised this way.

Bordered systems (Schur complement on the global unknowns)
-----------------------------------------------------------
For :math:`\begin{pmatrix} A & C\\ R & K\end{pmatrix}\begin{pmatrix}x\\ z\end{pmatrix}
= \begin{pmatrix}b\\ g\end{pmatrix}`: :math:`X = A^{-1}C` (``k`` extra solves, done once at
factorisation), :math:`S = K - R X` (a dense ``k x k`` Schur complement, LU-factorised),
then :math:`z = S^{-1}(g - R A^{-1} b)` and :math:`x = A^{-1} b - X z`. The transpose uses
:math:`S^T = K^T - C^T A^{-T} R^T` with the same factors of :math:`A` and :math:`S`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
from jaxtyping import Array, Float, Int

from ._jit import filter_jit

from .structured_jacobian import BorderedBlockTridiagonal


__all__ = [
    "BlockTridiagonalInverse",
    "BlockTridiagonalLU",
    "SMALL_BLOCK",
    "BorderedLU",
    "factor_block_tridiagonal",
    "factor_bordered",
    "factor_bordered_solve",
    "solve_bordered",
]


#: Blocks of at most this many rows use explicit inverses and prefix-scan solves
#: (:class:`BlockTridiagonalInverse`); 0 (the default) keeps the sequential LU sweeps for
#: every size. Read when a program is traced. Measured (``benchmarks/results/
#: block_solves.md``): a 1D Newton solve is 1.9x faster at n = 2048 and no faster at
#: n <= 512 with 8, while its program grows by 21-35 % and compiles about 1.7x slower -- at
#: the grid sizes the scenes use, compilation is the larger cost, so it is opt-in.
SMALL_BLOCK = 0
FACTOR_UNROLL = 4  # unrolling of the small-block factorisation scan


def _pad_front(x):
    return jnp.concatenate([jnp.zeros((1,) + x.shape[1:], x.dtype), x], axis=0)


def _pad_back(x):
    return jnp.concatenate([x, jnp.zeros((1,) + x.shape[1:], x.dtype)], axis=0)


def _as_matrix_rhs(b, n, m):
    b = jnp.asarray(b)
    if b.shape[:2] != (n, m) or b.ndim not in (2, 3):
        raise ValueError(
            f"right-hand side must have shape ({n}, {m}) or ({n}, {m}, r), got {b.shape}"
        )
    return (b[..., None], True) if b.ndim == 2 else (b, False)


def _rhs_like(b, blocks):
    """``b`` as ``(n, m, r)`` in the dtype of the solve with factor ``blocks (n, m, m)``,
    and whether it was a single right-hand side."""
    n, m, _ = blocks.shape
    B, squeeze = _as_matrix_rhs(b, n, m)
    return B.astype(jnp.result_type(B.dtype, blocks.dtype)), squeeze


def _lu_apply(lu, perm, v, trans=False):
    r""":math:`\hat D^{-1} v` (or :math:`\hat D^{-T} v`) from the LU factors ``lu`` and the row
    permutation ``perm`` (:math:`\hat D[\mathrm{perm}] = L U`): a gather and two triangular
    solves. ``jax.scipy.linalg.lu_solve`` would also turn the pivots into the permutation
    on every call, a loop over the ``m`` rows -- half the time of a sweep step."""
    tri = jax.lax.linalg.triangular_solve
    if not trans:
        x = tri(lu, v[perm], left_side=True, lower=True, unit_diagonal=True)
        return tri(lu, x, left_side=True, lower=False)
    x = tri(lu, v, left_side=True, lower=False, transpose_a=True)
    x = tri(lu, x, left_side=True, lower=True, unit_diagonal=True, transpose_a=True)
    return jnp.zeros_like(x).at[perm].set(x)


class BlockTridiagonalLU(eqx.Module):
    r"""Block LU factors of a block-tridiagonal matrix (module docstring).

    Attributes
    ----------
    lu, perm : Array, shapes (n, m, m) and (n, m)
        LAPACK-style LU factors of each :math:`\hat D_i` and their row permutations
        (:math:`\hat D_i[\mathrm{perm}_i] = L_i U_i`).
    G : Array, shape (n, m, m)
        :math:`G_i = \hat D_i^{-1} U_i`, with :math:`G_{n-1} = 0`.
    lower : Array, shape (n, m, m)
        Sub-diagonal blocks :math:`L_i = A_{i+1,i}`, padded with :math:`L_{n-1} = 0`.
    """

    lu: Float[Array, "n m m"]
    perm: Int[Array, "n m"]
    G: Float[Array, "n m m"]
    lower: Float[Array, "n m m"]

    @filter_jit
    def solve(self, b: Float[Array, "n m *r"]) -> Float[Array, "n m *r"]:
        """Solve ``A x = b`` for ``b`` of shape ``(n, m)`` or ``(n, m, r)``."""
        B, squeeze = _rhs_like(b, self.lu)

        def fwd(y_prev, inp):
            lu, perm, L_prev, b_i = inp
            y = _lu_apply(lu, perm, b_i - L_prev @ y_prev)
            return y, y

        lower_prev = _pad_front(self.lower[:-1])  # L_{i-1}, L_{-1} = 0
        _, Yf = jax.lax.scan(fwd, jnp.zeros_like(B[0]), (self.lu, self.perm, lower_prev, B))

        def bwd(x_next, inp):
            G_i, y_i = inp
            x = y_i - G_i @ x_next
            return x, x

        _, X = jax.lax.scan(bwd, jnp.zeros_like(B[0]), (self.G, Yf), reverse=True)
        return X[..., 0] if squeeze else X

    @filter_jit
    def solve_transpose(self, b: Float[Array, "n m *r"]) -> Float[Array, "n m *r"]:
        """Solve ``A^T x = b`` with the same factors, ``b`` of shape ``(n, m)`` or ``(n, m, r)``."""
        B, squeeze = _rhs_like(b, self.lu)

        def fwd(w_prev, inp):  # U^T w = b:  w_i = b_i - G_{i-1}^T w_{i-1}
            G_prev, b_i = inp
            w = b_i - G_prev.T @ w_prev
            return w, w

        G_prev = _pad_front(self.G[:-1])
        _, W = jax.lax.scan(fwd, jnp.zeros_like(B[0]), (G_prev, B))

        def bwd(x_next, inp):  # L^T x = w:  x_i = D_i^{-T} (w_i - L_i^T x_{i+1})
            lu, perm, L_i, w_i = inp
            x = _lu_apply(lu, perm, w_i - L_i.T @ x_next, trans=True)
            return x, x

        _, X = jax.lax.scan(
            bwd, jnp.zeros_like(B[0]), (self.lu, self.perm, self.lower, W), reverse=True
        )
        return X[..., 0] if squeeze else X


def _small_inverse(A: Float[Array, "m m"]) -> Float[Array, "m m"]:
    """Inverse of a small matrix by Gauss-Jordan elimination with partial pivoting, unrolled
    over the columns (plain array operations: no LAPACK call per block). A singular matrix
    gives non-finite entries."""
    m = A.shape[-1]
    M = jnp.concatenate([A, jnp.eye(m, dtype=A.dtype)], axis=-1)
    for j in range(m):
        p = j + jnp.argmax(jnp.abs(M[j:, j]))
        row_j, row_p = M[j], M[p]
        M = M.at[p].set(row_j).at[j].set(row_p)
        pivot_row = M[j] / M[j, j]
        M = (M - jnp.outer(M[:, j], pivot_row)).at[j].set(pivot_row)
    return M[:, m:]


def _affine_recurrence(Q: Float[Array, "n m m"], c: Float[Array, "n m r"]) -> Array:
    """``y_i = c_i + Q_i y_{i-1}`` with ``y_{-1} = 0`` by a parallel prefix scan."""

    def compose(a, b):  # b after a
        Qa, ca = a
        Qb, cb = b
        return Qb @ Qa, cb + Qb @ ca

    return jax.lax.associative_scan(compose, (Q, c))[1]


class BlockTridiagonalInverse(eqx.Module):
    r"""Block LU factors of a block-tridiagonal matrix with small blocks, kept as the explicit
    inverses :math:`\hat D_i^{-1}` (module docstring); solves are parallel prefix scans.

    Attributes
    ----------
    inv : Array, shape (n, m, m)
        :math:`\hat D_i^{-1}`.
    G : Array, shape (n, m, m)
        :math:`G_i = \hat D_i^{-1} U_i`, with :math:`G_{n-1} = 0`.
    lower : Array, shape (n, m, m)
        Sub-diagonal blocks :math:`L_i = A_{i+1,i}`, padded with :math:`L_{n-1} = 0`.
    """

    inv: Float[Array, "n m m"]
    G: Float[Array, "n m m"]
    lower: Float[Array, "n m m"]

    @filter_jit
    def solve(self, b: Float[Array, "n m *r"]) -> Float[Array, "n m *r"]:
        """Solve ``A x = b`` for ``b`` of shape ``(n, m)`` or ``(n, m, r)``."""
        B, squeeze = _rhs_like(b, self.inv)
        Q = -self.inv @ _pad_front(self.lower[:-1])  # -D_i^{-1} L_{i-1}
        y = _affine_recurrence(Q, self.inv @ B)
        x = _affine_recurrence(-self.G[::-1], y[::-1])[::-1]
        return x[..., 0] if squeeze else x

    @filter_jit
    def solve_transpose(self, b: Float[Array, "n m *r"]) -> Float[Array, "n m *r"]:
        """Solve ``A^T x = b`` with the same factors, ``b`` of shape ``(n, m)`` or ``(n, m, r)``."""
        B, squeeze = _rhs_like(b, self.inv)
        w = _affine_recurrence(-jnp.swapaxes(_pad_front(self.G[:-1]), 1, 2), B)
        invT = jnp.swapaxes(self.inv, 1, 2)
        Q = -invT @ jnp.swapaxes(self.lower, 1, 2)  # -D_i^{-T} L_i^T
        x = _affine_recurrence(Q[::-1], (invT @ w)[::-1])[::-1]
        return x[..., 0] if squeeze else x


def _sweep(lower, diag, upper, factor, unroll=1):
    r"""The block LU recurrence shared by both kinds of factors: the Schur complement
    :math:`\hat D_i = D_i - L_{i-1} G_{i-1}` of each block, ``factor(hat_D_i, U_i) ->
    (G_i, kept)`` with :math:`G_i = \hat D_i^{-1} U_i` (``U_{n-1} = 0``, so
    :math:`G_{n-1} = 0`). Returns ``(kept stacked over the blocks, G)``."""

    def step(G_prev, inp):
        D_i, L_prev, U_i = inp
        G_i, kept = factor(D_i - L_prev @ G_prev, U_i)
        return G_i, (kept, G_i)

    _, (kept, G) = jax.lax.scan(
        step, jnp.zeros_like(diag[0]), (diag, _pad_front(lower), _pad_back(upper)),
        unroll=min(unroll, diag.shape[0]))
    return kept, G


def _factor_small(lower, diag, upper) -> BlockTridiagonalInverse:
    def factor(D, U):
        inv = _small_inverse(D)
        return inv @ U, inv

    inv, G = _sweep(lower, diag, upper, factor, unroll=FACTOR_UNROLL)
    return BlockTridiagonalInverse(inv=inv, G=G, lower=_pad_back(lower))


@filter_jit
def factor_block_tridiagonal(
    lower: Float[Array, "n-1 m m"],
    diag: Float[Array, "n m m"],
    upper: Float[Array, "n-1 m m"],
) -> BlockTridiagonalLU:
    r"""Block LU factorisation of a block-tridiagonal matrix, :math:`O(n m^3)`.

    Parameters
    ----------
    lower, diag, upper : Array
        Shapes ``(n-1, m, m)``, ``(n, m, m)``, ``(n-1, m, m)``; ``lower[i] = A[i+1, i]``,
        ``upper[i] = A[i, i+1]``.

    Returns
    -------
    BlockTridiagonalLU or BlockTridiagonalInverse
        Factors (explicit block inverses for blocks of at most :data:`SMALL_BLOCK` rows, LU
        factors otherwise; both have ``solve`` and ``solve_transpose``); a singular
        :math:`\hat D_i` gives non-finite entries (no error is raised, so that callers under
        ``jit`` can test ``jnp.isfinite``).
    """
    diag = jnp.asarray(diag)
    dtype = jnp.result_type(lower, diag, upper)
    diag = diag.astype(dtype)
    lower = jnp.asarray(lower, dtype)
    upper = jnp.asarray(upper, dtype)
    if diag.shape[-1] <= SMALL_BLOCK:
        return _factor_small(lower, diag, upper)

    def factor(D, U):
        lu, piv = jsl.lu_factor(D)
        return jsl.lu_solve((lu, piv), U), (lu, piv)

    (lu, piv), G = _sweep(lower, diag, upper, factor)
    # the permutations of all blocks at once, after the sweep (once, not in every solve)
    perm = jax.vmap(lambda p: jax.lax.linalg.lu_pivots_to_permutation(p, p.shape[0]))(piv)
    return BlockTridiagonalLU(lu=lu, perm=perm, G=G, lower=_pad_back(lower))


class BorderedLU(eqx.Module):
    r"""Factors of a bordered block-tridiagonal matrix by the Schur complement (module docstring).

    Attributes
    ----------
    tri : BlockTridiagonalLU
        Factors of the block-tridiagonal part :math:`A`.
    X : Array, shape (n, m, k)
        :math:`A^{-1} C`.
    S_lu, S_piv : Array, shapes (k, k), (k,)
        LU factors of the Schur complement :math:`S = K - R A^{-1} C`.
    col, row : Array
        :math:`C` (n, m, k) and :math:`R` (k, n, m), kept for the transposed solve.
    """

    tri: BlockTridiagonalLU | BlockTridiagonalInverse
    X: Float[Array, "n m k"]
    S_lu: Float[Array, "k k"]
    S_piv: Int[Array, " k"]
    col: Float[Array, "n m k"]
    row: Float[Array, "k n m"]

    @classmethod
    def zeros(cls, n: int, m: int, k: int, dtype) -> BorderedLU:
        """Zero factors of these sizes (a placeholder in loop carries; not a factorisation)."""
        z = lambda *s: jnp.zeros(s, dtype)  # noqa: E731
        if m <= SMALL_BLOCK:
            tri = BlockTridiagonalInverse(inv=z(n, m, m), G=z(n, m, m), lower=z(n, m, m))
        else:
            tri = BlockTridiagonalLU(lu=z(n, m, m), perm=jnp.zeros((n, m), jnp.int32),
                                     G=z(n, m, m), lower=z(n, m, m))
        return cls(tri=tri, X=z(n, m, k), S_lu=z(k, k), S_piv=jnp.zeros((k,), jnp.int32),
                   col=z(n, m, k), row=z(k, n, m))

    @filter_jit
    def solve(self, b_loc: Float[Array, "n m"], b_glob: Float[Array, " k"]) -> tuple[Array, Array]:
        """Solve ``J (x, z) = (b_loc, b_glob)``; returns ``x`` (n, m) and ``z`` (k,)."""
        y = self.tri.solve(b_loc)
        if self.S_lu.shape[0] == 0:
            return y, jnp.zeros((0,), y.dtype)
        z = jsl.lu_solve((self.S_lu, self.S_piv), b_glob - jnp.einsum("kia,ia->k", self.row, y))
        return y - jnp.einsum("iak,k->ia", self.X, z), z

    @filter_jit
    def solve_transpose(
        self, b_loc: Float[Array, "n m"], b_glob: Float[Array, " k"]
    ) -> tuple[Array, Array]:
        """Solve ``J^T (x, z) = (b_loc, b_glob)`` reusing the factors of ``A`` and ``S``."""
        k = self.S_lu.shape[0]
        if k == 0:
            return self.tri.solve_transpose(b_loc), jnp.zeros((0,), self.S_lu.dtype)
        rhs = jnp.concatenate(
            [jnp.asarray(b_loc)[..., None], jnp.moveaxis(self.row, 0, -1)], axis=-1
        )
        sol = self.tri.solve_transpose(rhs)  # [A^{-T} b, A^{-T} R^T]
        y, W = sol[..., 0], sol[..., 1:]
        z = jsl.lu_solve(
            (self.S_lu, self.S_piv), b_glob - jnp.einsum("iak,ia->k", self.col, y), trans=1
        )
        return y - jnp.einsum("iak,k->ia", W, z), z


@filter_jit
def factor_bordered(jac: BorderedBlockTridiagonal) -> BorderedLU:
    r"""Factorise a :class:`BorderedBlockTridiagonal` matrix.

    Cost :math:`O(n m^3 + n m^2 k + k^3)`: one block LU of :math:`A`, ``k`` block solves for
    :math:`A^{-1}C`, a dense LU of the ``k x k`` Schur complement.
    """
    tri = factor_block_tridiagonal(jac.lower, jac.diag, jac.upper)
    n, m, k = jac.shape_nmk
    dtype = tri.G.dtype
    if k == 0:
        X = jnp.zeros((n, m, 0), dtype)
        return BorderedLU(tri=tri, X=X, S_lu=jnp.zeros((0, 0), dtype),
                          S_piv=jnp.zeros((0,), jnp.int32), col=jac.col, row=jac.row)
    X = tri.solve(jac.col)
    S = jac.corner - jnp.einsum("kia,ial->kl", jac.row, X)
    S_lu, S_piv = jsl.lu_factor(S)
    return BorderedLU(tri=tri, X=X, S_lu=S_lu, S_piv=S_piv, col=jac.col, row=jac.row)


@filter_jit
def factor_bordered_solve(
    jac: BorderedBlockTridiagonal, b_loc: Float[Array, "n m r"], b_glob: Float[Array, "k r"]
) -> tuple[BorderedLU, Array, Array]:
    r"""Factorise ``jac`` and solve ``J (x, z) = (b_loc, b_glob)`` for ``r`` right-hand sides,
    with :math:`A^{-1} C` and :math:`A^{-1} b` from ONE block sweep of ``k + r`` columns
    (:func:`factor_bordered` followed by a solve sweeps twice). Returns the factors (as
    :func:`factor_bordered`) and ``x (n, m, r)``, ``z (k, r)``."""
    tri = factor_block_tridiagonal(jac.lower, jac.diag, jac.upper)
    n, m, k = jac.shape_nmk
    dtype = tri.G.dtype
    b_loc = jnp.asarray(b_loc, dtype)
    if k == 0:
        lu = BorderedLU(tri=tri, X=jnp.zeros((n, m, 0), dtype), S_lu=jnp.zeros((0, 0), dtype),
                        S_piv=jnp.zeros((0,), jnp.int32), col=jac.col, row=jac.row)
        return lu, tri.solve(b_loc), jnp.zeros((0, b_loc.shape[-1]), dtype)
    sol = tri.solve(jnp.concatenate([jac.col.astype(dtype), b_loc], axis=-1))
    X, y = sol[..., :k], sol[..., k:]
    S_lu, S_piv = jsl.lu_factor(jac.corner - jnp.einsum("kia,ial->kl", jac.row, X))
    z = jsl.lu_solve((S_lu, S_piv), b_glob - jnp.einsum("kia,iar->kr", jac.row, y))
    lu = BorderedLU(tri=tri, X=X, S_lu=S_lu, S_piv=S_piv, col=jac.col, row=jac.row)
    return lu, y - jnp.einsum("iak,kr->iar", X, z), z


@filter_jit
def solve_bordered(
    jac: BorderedBlockTridiagonal, b_loc: Float[Array, "n m"], b_glob: Float[Array, " k"]
) -> tuple[Array, Array]:
    """Solve ``J (x, z) = (b_loc, b_glob)`` (factorise, then :meth:`BorderedLU.solve`)."""
    return factor_bordered(jac).solve(b_loc, b_glob)
