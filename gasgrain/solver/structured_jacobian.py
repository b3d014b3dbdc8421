r"""Exact, cheap assembly of bordered block-tridiagonal Jacobians.

Conventions
-----------
A structured residual is a function ``fn(Y, z, args) -> (F_loc, F_glob)`` with

* ``Y``: local unknowns, shape ``(n, m)``: ``n`` cells (ghost cells included), ``m`` fields;
* ``z``: global unknowns, shape ``(k,)``;
* ``F_loc``: local residuals, shape ``(n, m)``; ``F_loc[i]`` may depend on ``Y[i-1]``,
  ``Y[i]``, ``Y[i+1]`` and on all of ``z`` only (a three-point stencil);
* ``F_glob``: global residuals, shape ``(k,)``, which may depend on every cell.

Stacking the unknowns as ``y = (Y.ravel(), z)`` the Jacobian is

.. math::

    J = \begin{pmatrix} A & C \\ R & K \end{pmatrix},\qquad
    A_{ij} = \frac{\partial F^{loc}_i}{\partial Y_j}\ (=0 \text{ for } |i-j|>1),\quad
    C = \frac{\partial F^{loc}}{\partial z},\quad
    R = \frac{\partial F^{glob}}{\partial Y},\quad
    K = \frac{\partial F^{glob}}{\partial z}.

:class:`BorderedBlockTridiagonal` stores ``A`` by its three block diagonals with
``diag[i] = A_{i,i}``, ``lower[i] = A_{i+1,i}``, ``upper[i] = A_{i,i+1}``, each block indexed
``[field of the equation, field of the unknown]``; ``col = C`` with shape ``(n, m, k)``,
``row = R`` with shape ``(k, n, m)`` and ``corner = K`` with shape ``(k, k)``.

Assembly cost (:func:`structured_jacobian`): ``3 m`` coloured JVPs give the whole of ``A``
(colour = cell index mod 3: the three cells of any stencil have distinct colours, so seeding
every cell of one colour at once does not mix columns), ``k`` JVPs give ``C`` and ``K``, and
``k`` VJPs give ``R``, i.e. ``O(3m + 2k)`` residual evaluations independently of ``n``
(Curtis, Powell & Reid 1974 colouring). The stencil is *assumed*, not checked: a residual
that couples cells further apart is assembled wrongly (the tests compare with ``jax.jacfwd``).

Sparse blocks (:class:`BlockPattern`)
-------------------------------------
When the blocks are large and sparse (a 2D grid stored as radial columns: one block = every z
cell of a column), the ``3 m`` seeds above are wasteful. A :class:`BlockPattern` gives each of
the ``m`` unknowns of a block a colour ``c < C`` such that every residual row ``a`` depends, in
each neighbouring block, on at most one unknown of each colour, namely ``candidates[a, c]``
(``-1``: none). Seeding all unknowns of block colour ``i mod 3`` and unknown colour ``c`` at once
then gives every block entry exactly, from ``3 C`` JVPs. Rows that depend on many unknowns of
one colour (a depth average) are listed in ``dense_rows`` and obtained instead by ``3 d``
coloured VJPs (rows of blocks ``i`` and ``i + 3`` touch disjoint blocks). A 2D ``nr x nz`` grid
with a 5-point stencil needs ``C = 3 m_f + 1`` colours, independent of ``nz`` (Curtis, Powell &
Reid 1974; Coleman & Moré 1983, SIAM J. Numer. Anal. 20, 187).

Rows assembled by reverse mode, alone (:class:`StructuredResidual`)
------------------------------------------------------------------
Transposing the linearisation of the whole residual for ``3 d + k`` rows transposes every
term of it, although only the dense and global rows get a cotangent: it is the largest part
of the assembly's program (71 of some 500 fused kernels of the 2D Newton-Krylov solver). A
residual that also provides ``rows(Y, z, args) -> (F_loc[:, dense_rows], F_glob)``, the same
rows computed on their own (typically a few cheap terms: a depth average, a volume mean), has
those rows assembled by transposing the linearisation of ``rows`` instead; the forward
products still come from the residual's own linearisation. ``rows`` must equal those rows of
``fn`` (the tests compare the assembly with ``jax.jacfwd`` of ``fn``); with another pattern
(``rows`` giving a number of dense rows other than the pattern's) it is not used.

No physics here (STYLE §4.2: the solver knows only the residual).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._jit import filter_jit, trace_once


__all__ = [
    "BlockPattern",
    "BorderedBlockTridiagonal",
    "StructuredResidual",
    "structured_jacobian",
    "value_and_structured_jacobian",
]


class StructuredResidual:
    """A structured residual ``fn(Y, z, args) -> (F_loc, F_glob)`` with its dense and global
    rows alone, ``rows(Y, z, args) -> (F_loc[:, pattern.dense_rows], F_glob)`` (module
    docstring). Called like ``fn``; every solver of :mod:`gasgrain.solver` accepts it where it
    accepts ``fn`` and then assembles those rows from ``rows``. Hashed by identity: build it
    once per residual (compiled programs are cached on it)."""

    __slots__ = ("fn", "rows", "__weakref__")

    def __init__(self, fn: Callable, rows: Callable):
        self.fn = fn
        self.rows = rows

    def __call__(self, Y, z, args=None):
        return self.fn(Y, z, args)


def trace_residual(fn):
    """:func:`~gasgrain.solver._jit.trace_once` of a residual, keeping its ``rows``."""
    if isinstance(fn, StructuredResidual):
        return StructuredResidual(trace_once(fn.fn), trace_once(fn.rows))
    return trace_once(fn)


def rows_linearisation(fn, Y, z, args):
    """The linearisation ``(dY, dz) -> (dense rows, dF_glob)`` of ``fn.rows`` at ``(Y, z)``
    (None for a plain residual): what :func:`_assemble` transposes instead of the whole
    residual."""
    if not isinstance(fn, StructuredResidual):
        return None
    _, lin = jax.linearize(lambda a, b: fn.rows(a, b, args), Y, z)
    return lambda t: lin(*t)


class BorderedBlockTridiagonal(eqx.Module):
    r"""A bordered block-tridiagonal matrix (see the module docstring for the layout).

    Attributes
    ----------
    lower : Array, shape (n-1, m, m)
        ``lower[i] = dF_loc[i+1] / dY[i]``.
    diag : Array, shape (n, m, m)
        ``diag[i] = dF_loc[i] / dY[i]``.
    upper : Array, shape (n-1, m, m)
        ``upper[i] = dF_loc[i] / dY[i+1]``.
    col : Array, shape (n, m, k)
        ``dF_loc / dz``.
    row : Array, shape (k, n, m)
        ``dF_glob / dY``.
    corner : Array, shape (k, k)
        ``dF_glob / dz``.
    """

    lower: Float[Array, "n-1 m m"]
    diag: Float[Array, "n m m"]
    upper: Float[Array, "n-1 m m"]
    col: Float[Array, "n m k"]
    row: Float[Array, "k n m"]
    corner: Float[Array, "k k"]

    @classmethod
    def zeros(cls, n: int, m: int, k: int, dtype) -> BorderedBlockTridiagonal:
        """The zero matrix of these sizes (a placeholder in loop carries)."""
        z = lambda *s: jnp.zeros(s, dtype)  # noqa: E731
        return cls(lower=z(max(n - 1, 0), m, m), diag=z(n, m, m), upper=z(max(n - 1, 0), m, m),
                   col=z(n, m, k), row=z(k, n, m), corner=z(k, k))

    @property
    def shape_nmk(self) -> tuple[int, int, int]:
        """Static sizes ``(n, m, k)``."""
        n, m, _ = self.diag.shape
        return n, m, self.corner.shape[0]

    def tridiagonal_mv(self, V: Float[Array, "n m"]) -> Float[Array, "n m"]:
        """Product ``A V`` of the block-tridiagonal part with ``V`` of shape ``(n, m)``."""
        out = jnp.einsum("iab,ib->ia", self.diag, V)
        out = out.at[:-1].add(jnp.einsum("iab,ib->ia", self.upper, V[1:]))
        out = out.at[1:].add(jnp.einsum("iab,ib->ia", self.lower, V[:-1]))
        return out

    def mv(self, V: Float[Array, "n m"], w: Float[Array, " k"]) -> tuple[Array, Array]:
        """Matrix-vector product ``J (V, w) = (A V + C w, R V + K w)``."""
        loc = self.tridiagonal_mv(V) + jnp.einsum("iak,k->ia", self.col, w)
        glob = jnp.einsum("kia,ia->k", self.row, V) + self.corner @ w
        return loc, glob

    def transpose_mv(self, V: Float[Array, "n m"], w: Float[Array, " k"]) -> tuple[Array, Array]:
        """Product with the transpose, ``J^T (V, w) = (A^T V + R^T w, C^T V + K^T w)``."""
        loc = jnp.einsum("iba,ib->ia", self.diag, V)
        # (A^T V)_j = sum_i A_ij^T V_i:  A_{j-1,j} = upper[j-1], A_{j+1,j} = lower[j].
        loc = loc.at[1:].add(jnp.einsum("iba,ib->ia", self.upper, V[:-1]))
        loc = loc.at[:-1].add(jnp.einsum("iba,ib->ia", self.lower, V[1:]))
        loc = loc + jnp.einsum("kia,k->ia", self.row, w)
        glob = jnp.einsum("iak,ia->k", self.col, V) + self.corner.T @ w
        return loc, glob

    def transpose(self) -> BorderedBlockTridiagonal:
        """The transposed matrix, in the same storage."""
        return BorderedBlockTridiagonal(
            lower=jnp.swapaxes(self.upper, -1, -2),
            diag=jnp.swapaxes(self.diag, -1, -2),
            upper=jnp.swapaxes(self.lower, -1, -2),
            col=jnp.transpose(self.row, (1, 2, 0)),
            row=jnp.transpose(self.col, (2, 0, 1)),
            corner=self.corner.T,
        )

    def add_to_diagonal(self, shift: Float[Array, "..."]) -> BorderedBlockTridiagonal:
        """Return ``A + diag(shift)`` (local part only; ``shift`` broadcasts to ``(n, m)``).

        Used by pseudo-transient continuation (``A + I/dt``).
        """
        n, m, _ = self.shape_nmk
        s = jnp.broadcast_to(jnp.asarray(shift, self.diag.dtype), (n, m))
        eye = jnp.eye(m, dtype=self.diag.dtype)
        return eqx.tree_at(lambda j: j.diag, self, self.diag + s[:, :, None] * eye[None])

    def to_dense(self) -> Float[Array, "nm+k nm+k"]:
        """Dense ``(n m + k, n m + k)`` matrix, unknowns ordered ``(Y.ravel(), z)`` (tests only)."""
        n, m, k = self.shape_nmk
        A = jnp.zeros((n, m, n, m), self.diag.dtype)
        i = jnp.arange(n)
        A = A.at[i, :, i, :].set(self.diag)
        if n > 1:
            A = A.at[i[1:], :, i[:-1], :].set(self.lower)
            A = A.at[i[:-1], :, i[1:], :].set(self.upper)
        top = jnp.concatenate([A.reshape(n * m, n * m), self.col.reshape(n * m, k)], axis=1)
        bottom = jnp.concatenate([self.row.reshape(k, n * m), self.corner], axis=1)
        return jnp.concatenate([top, bottom], axis=0)


class BlockPattern:
    """Sparsity of the blocks of a block-tridiagonal Jacobian (module docstring).

    A static value, like a shape: its arrays are read-only numpy integer arrays, the pattern
    is hashed and compared by them (compiled programs are cached on it) and traced programs
    use its entries as constants (the assembly's gathers and scatters then have constant
    indices).

    Attributes
    ----------
    colours : int array, shape (m,)
        Colour ``< C`` of each unknown of a block.
    candidates : int array, shape (m, C)
        ``candidates[a, c]``: the one unknown of colour ``c`` (in any neighbouring block, the
        block itself included) that residual row ``a`` may depend on, or ``-1``.
    dense_rows : int array, shape (d,)
        Rows of a block that may depend on any unknown of the neighbouring blocks (assembled
        by reverse mode). Their ``candidates`` are ignored.
    """

    __slots__ = ("colours", "candidates", "dense_rows", "_key")

    def __init__(self, colours, candidates, dense_rows):
        arrays = []
        for name, a in (("colours", colours), ("candidates", candidates),
                        ("dense_rows", dense_rows)):
            a = np.array(a)
            if not np.issubdtype(a.dtype, np.integer) and a.size:
                raise TypeError(f"BlockPattern.{name} must hold integers, got {a.dtype}")
            a = a.astype(np.int64)
            a.setflags(write=False)
            arrays.append(a)
        self.colours, self.candidates, self.dense_rows = arrays
        self._key = tuple((a.shape, a.tobytes()) for a in arrays)

    def __hash__(self):
        return hash(self._key)

    def __eq__(self, other):
        return isinstance(other, BlockPattern) and self._key == other._key

    def __repr__(self):
        m, C = self.candidates.shape
        return f"BlockPattern(m={m}, colours={C}, dense_rows={self.dense_rows.tolist()})"

    @property
    def n_colours(self) -> int:
        return int(self.candidates.shape[1])


def dense_block_pattern(m: int) -> BlockPattern:
    """The pattern of dense ``m x m`` blocks: one colour per unknown (the default)."""
    return BlockPattern(
        colours=np.arange(m), candidates=np.tile(np.arange(m), (m, 1)),
        dense_rows=np.zeros((0,), int),
    )


@filter_jit
def value_and_structured_jacobian(
    fn: Callable[[Array, Array, Any], tuple[Array, Array]],
    Y: Float[Array, "n m"],
    z: Float[Array, " k"],
    args: Any = None,
    pattern: BlockPattern | None = None,
) -> tuple[tuple[Array, Array], BorderedBlockTridiagonal]:
    r"""Residual and its exact bordered block-tridiagonal Jacobian at ``(Y, z)``.

    Parameters
    ----------
    fn : callable
        ``fn(Y, z, args) -> (F_loc, F_glob)`` with a three-point stencil in ``Y`` (module
        docstring).
    Y : Array, shape (n, m)
        Local unknowns.
    z : Array, shape (k,)
        Global unknowns.
    args : pytree
        Passed through to ``fn``.
    pattern : BlockPattern, optional
        Sparsity of the blocks; default dense blocks (``3 m`` seeds).

    Returns
    -------
    (F_loc, F_glob) : tuple of Array
        The residual at ``(Y, z)``.
    jac : BorderedBlockTridiagonal
        Its Jacobian, exact to round-off.

    Notes
    -----
    Uses ``3 C + k`` forward-mode products (one linearisation, vmapped; ``C = m`` for dense
    blocks) and ``k`` (plus ``3 d`` for dense rows) reverse-mode products. With seeds
    :math:`S_{c,b}` = unit vector in field ``b`` on every cell
    :math:`j \equiv c \pmod 3`, the product :math:`(A S_{c,b})_i` equals column ``b`` of block
    :math:`A_{i,j}` for the unique :math:`j \in \{i-1,i,i+1\}` with :math:`j \equiv c`.
    """
    Y = jnp.asarray(Y)
    z = jnp.asarray(z)
    n, m = Y.shape
    (k,) = z.shape
    dtype = jnp.result_type(Y.dtype, z.dtype)

    def f(Yz):
        return fn(Yz[0], Yz[1], args)

    (F_loc, F_glob), lin = jax.linearize(f, (Y, z))
    jac = _assemble(lin, n, m, k, dtype, pattern, rows_linearisation(fn, Y, z, args))
    return (F_loc, F_glob), jac


def _assemble(lin, n, m, k, dtype, pattern=None, rows_lin=None) -> BorderedBlockTridiagonal:
    """The bordered block-tridiagonal Jacobian from the linearisation ``lin((dY, dz))`` of a
    structured residual: ONE vmapped forward product over all ``3 C + k`` seeds and ONE
    vmapped transpose over all ``3 d + k`` cotangents, of ``lin`` or, when given, of
    ``rows_lin((dY, dz)) -> (dense rows (n, d), dF_glob)`` (:func:`rows_linearisation`; the
    residual is traced once, by the caller's ``jax.linearize``; nothing here re-traces it)."""
    if pattern is None:
        pattern = dense_block_pattern(m)
    colours = pattern.colours
    cand = pattern.candidates
    C = pattern.n_colours
    d = int(pattern.dense_rows.shape[0])

    # --- 3C coloured seeds (block colour i mod 3 x unknown colour c) and k seeds of z,
    # batched into one product with the linearisation.
    # (every index below is a constant of the program, numpy; the seeds are built in the
    # program from small masks, not embedded as (3C + k, n, m) constants)
    cells = np.arange(n)
    block_mask = (cells[None, :] % 3 == np.arange(3)[:, None]).astype(dtype)  # (3, n)
    unk_mask = (colours[None, :] == np.arange(C)[:, None]).astype(dtype)  # (C, m)
    seeds_Y = (jnp.asarray(block_mask)[:, None, :, None]
               * jnp.asarray(unk_mask)[None, :, None, :]).reshape(3 * C, n, m)
    seeds_Y = jnp.concatenate([seeds_Y, jnp.zeros((k, n, m), dtype)])
    seeds_z = jnp.concatenate([jnp.zeros((3 * C, k), dtype), jnp.eye(k, dtype=dtype)])
    out_loc, out_glob = jax.vmap(lambda a, b: lin((a, b)))(seeds_Y, seeds_z)
    out = out_loc[: 3 * C].reshape(3, C, n, m)  # [block colour, unknown colour c, block i, row a]

    # Scatter: entry [a, cand[a, c]] of block (i_eq, j_unk) is out[j_unk % 3, c, i_eq, a].
    rows_a = np.broadcast_to(np.arange(m)[:, None], (m, C))
    cols_b = np.where(cand >= 0, cand, m)  # -1 -> a dummy column m, dropped below

    def gather(i_eq, j_unk):
        vals = out[(j_unk % 3)[:, None], np.arange(C)[None, :], i_eq[:, None], :]  # (b, C, m)
        vals = jnp.swapaxes(vals, 1, 2)  # (b, m rows, C)
        blk = jnp.zeros((i_eq.shape[0], m, m + 1), dtype)
        return blk.at[:, rows_a, cols_b].set(vals)[:, :, :m]

    diag = gather(cells, cells)
    lower = gather(cells[1:], cells[:-1])
    upper = gather(cells[:-1], cells[1:])

    if d or k:
        # Reverse mode by transposing the SAME linearisation: 3 d coloured cotangents for the
        # dense rows (rows (i, a) with i = c mod 3 touch disjoint blocks) and k for dF_glob/dY.
        dense = pattern.dense_rows
        if rows_lin is not None:  # rows for another pattern (e.g. dense blocks): not used
            rows_shape = jax.eval_shape(
                rows_lin, (jax.ShapeDtypeStruct((n, m), dtype), jax.ShapeDtypeStruct((k,), dtype)))
            if rows_shape[0].shape != (n, d):
                rows_lin = None
        if rows_lin is None:
            lin_Y = lambda dY: lin((dY, jnp.zeros((k,), dtype)))  # noqa: E731
            cot_loc = block_mask[:, None, :, None] * (
                np.arange(m)[None, None, :] == dense[:, None, None])[None]
            width = m
        else:  # the dense rows and F_glob alone: a small transpose
            lin_Y = lambda dY: rows_lin((dY, jnp.zeros((k,), dtype)))  # noqa: E731
            cot_loc = block_mask[:, None, :, None] * np.eye(d, dtype=dtype)[None, :, None, :]
            width = d
        lin_T = jax.linear_transpose(lin_Y, jax.ShapeDtypeStruct((n, m), dtype))
        cot_loc = jnp.concatenate([jnp.asarray(cot_loc).reshape(3 * d, n, width),
                                   jnp.zeros((k, n, width), dtype)])
        cot_glob = jnp.concatenate([jnp.zeros((3 * d, k), dtype), jnp.eye(k, dtype=dtype)])
        (G_all,) = jax.vmap(lambda a, b: lin_T((a, b)))(cot_loc, cot_glob)
        if d:
            G = G_all[: 3 * d].reshape(3, d, n, m)  # [row block colour, dense row, block, unknown]
            diag = diag.at[:, dense, :].set(G[cells % 3, :, cells, :])
            lower = lower.at[:, dense, :].set(G[cells[1:] % 3, :, cells[:-1], :])
            upper = upper.at[:, dense, :].set(G[cells[:-1] % 3, :, cells[1:], :])

    if k == 0:  # no global unknowns: a plain block-tridiagonal system
        col = jnp.zeros((n, m, 0), dtype)
        row = jnp.zeros((0, n, m), dtype)
        corner = jnp.zeros((0, 0), dtype)
    else:
        col = jnp.moveaxis(out_loc[3 * C:], 0, -1)  # (n, m, k)
        corner = out_glob[3 * C:].T  # (k_eq, k_unk)
        row = G_all[3 * d:]  # (k, n, m)

    return BorderedBlockTridiagonal(
        lower=lower, diag=diag, upper=upper, col=col, row=row, corner=corner
    )


def structured_jacobian(
    fn: Callable[[Array, Array, Any], tuple[Array, Array]],
    Y: Float[Array, "n m"],
    z: Float[Array, " k"],
    args: Any = None,
    pattern: BlockPattern | None = None,
) -> BorderedBlockTridiagonal:
    """Exact bordered block-tridiagonal Jacobian of ``fn`` at ``(Y, z)``.

    See :func:`value_and_structured_jacobian`, of which this drops the residual value.
    """
    return value_and_structured_jacobian(fn, Y, z, args, pattern)[1]
