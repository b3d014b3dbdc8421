"""Structured steady-state solver: bordered block-tridiagonal Newton with implicit gradients.

The solver knows only a residual ``fn(Y, z, args) -> (F_loc, F_glob)`` with local unknowns
``Y`` of shape ``(n, m)`` (cells x fields, a three-point stencil) and global unknowns ``z`` of
shape ``(k,)``; it never imports physics (STYLE §4.2).

- ``structured_jacobian``: exact Jacobian by 3m coloured JVPs + k JVPs + k VJPs (of the
  dense and global rows alone for a ``StructuredResidual``);
- ``block_tridiagonal``: block-Thomas LU, bordered Schur-complement and transposed solves;
- ``newton``: damped Newton (Armijo line search, boxes, optional pseudo-transient continuation);
- ``anderson``: chord iteration with a given factorisation, Anderson-accelerated (sweeps);
- ``implicit``: ``steady_state``, differentiable in forward and reverse mode via ``custom_jvp``.
"""

from .block_tridiagonal import (
    BlockTridiagonalInverse as BlockTridiagonalInverse,
    BlockTridiagonalLU as BlockTridiagonalLU,
    BorderedLU as BorderedLU,
    factor_block_tridiagonal as factor_block_tridiagonal,
    factor_bordered as factor_bordered,
    factor_bordered_solve as factor_bordered_solve,
    solve_bordered as solve_bordered,
)
from .implicit import implicit_root as implicit_root, steady_state as steady_state
from .anderson import solve_chord as solve_chord
from .newton import (
    RESULTS as RESULTS,
    NewtonSolution as NewtonSolution,
    solve_structured as solve_structured,
)
from .structured_jacobian import (
    BlockPattern as BlockPattern,
    BorderedBlockTridiagonal as BorderedBlockTridiagonal,
    StructuredResidual as StructuredResidual,
    structured_jacobian as structured_jacobian,
    value_and_structured_jacobian as value_and_structured_jacobian,
)


__all__ = [
    "RESULTS",
    "BlockPattern",
    "BlockTridiagonalInverse",
    "BlockTridiagonalLU",
    "BorderedBlockTridiagonal",
    "BorderedLU",
    "NewtonSolution",
    "StructuredResidual",
    "factor_block_tridiagonal",
    "factor_bordered",
    "factor_bordered_solve",
    "implicit_root",
    "solve_bordered",
    "solve_chord",
    "solve_structured",
    "steady_state",
    "structured_jacobian",
    "value_and_structured_jacobian",
]
