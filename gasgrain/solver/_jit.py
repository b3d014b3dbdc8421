"""``filter_jit``: ``jax.jit`` with array leaves traced, everything else static, and the
compiler options that make XLA:CPU compile these solvers quickly.

Why not ``equinox.filter_jit``: it cannot pass compiler options to XLA.

Compiler options (:data:`COMPILER_OPTIONS`). XLA:CPU's newer MLIR "fusion emitters" spend
most of the compile time of these programs (hundreds of small fused kernels on arrays of a
few hundred elements); its classic LLVM emitters compile the same HLO about 1.7 times faster
and the solves run as fast (``benchmarks/results/compile_stages.md``). LLVM's optimisation
level 1 instead of XLA's default 3: the LLVM part of the compilation (about 60 % of it here)
takes 15-20 % less CPU time and the programs compile 8-14 % faster; the 1D solves run within
4 % of level 3 (best of interleaved rounds; the rounds themselves vary by 20 %), the 2D ones
as fast. Level 0 compiles 1.7x faster but solves 2-3x slower.

Both options are fields of XLA's ``DebugOptions``. Other backends ignore the first; the
second would set their LLVM level too, unmeasured there, so it is kept for XLA:CPU
(:func:`options_for`). They apply to the outermost ``jit`` of a program only: code that
wraps the solvers in its own ``jax.jit`` passes ``compiler_options=COMPILER_OPTIONS`` there
(``gasgrain.compilation.jit`` does).
"""

from __future__ import annotations

import functools
import os
from typing import Any

import jax
import numpy as np


__all__ = ["COMPILER_OPTIONS", "filter_jit", "lazy_jit", "options_for", "trace_once"]

COMPILER_OPTIONS: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False,
                                    "xla_backend_optimization_level": 1}
#: Options every XLA backend reads, measured on XLA:CPU only: other platforms keep XLA's own.
_CPU_ONLY = ("xla_backend_optimization_level",)


def options_for(platform: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """``options`` (default :data:`COMPILER_OPTIONS`) for a program compiled for ``platform``
    (``"cpu"``, ``"gpu"``, ...): without those that ``XLA_FLAGS`` sets (the user's choice, or
    the same values put there by :func:`gasgrain.compilation.use_fast_xla_flags`) and, on
    another platform than the CPU, without those measured on XLA:CPU only."""
    options = COMPILER_OPTIONS if options is None else options
    flags = os.environ.get("XLA_FLAGS", "")
    return {k: v for k, v in options.items()
            if f"--{k}=" not in flags and (platform == "cpu" or k not in _CPU_ONLY)}


class lazy_jit:  # noqa: N801  (used like jax.jit)
    """``jax.jit(fun, compiler_options=options_for(platform, options), **kwargs)`` built at
    its first use (call, ``lower``, ``trace``, ...), when the platform is known: decorating a
    function at import time does not start the JAX backend (which would then ignore the
    ``XLA_FLAGS`` that :func:`gasgrain.compilation.use_fast_xla_flags` sets later)."""

    def __init__(self, fun, options: dict[str, Any] | None = None, **kwargs):
        functools.update_wrapper(self, fun)
        self._fun, self._options, self._kwargs, self._jit = fun, options, kwargs, None

    def _jitted(self):
        if self._jit is None:
            opts = options_for(jax.default_backend(), self._options)
            self._jit = jax.jit(self._fun, compiler_options=opts or None, **self._kwargs)
        return self._jit

    def __call__(self, *args, **kwargs):
        return self._jitted()(*args, **kwargs)

    def __getattr__(self, name):  # lower, trace, eval_shape, ...
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._jitted(), name)


def _is_array(x) -> bool:
    return isinstance(x, (jax.Array, np.ndarray, np.generic))


class _Static:
    """Hashable static part of a call: the tree structure and the non-array leaves."""

    __slots__ = ("treedef", "leaves", "_hash")

    def __init__(self, treedef, leaves):
        self.treedef = treedef
        self.leaves = leaves
        self._hash = hash((treedef, leaves))

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return (isinstance(other, _Static) and self.treedef == other.treedef
                and self.leaves == other.leaves)


def filter_jit(fun=None, *, compiler_options: dict[str, Any] | None = None):
    """Jit ``fun`` tracing every array leaf of its arguments (jax or numpy arrays) and
    treating every other leaf (Python numbers, strings, functions) as static, like
    ``equinox.filter_jit``; compiled with ``compiler_options`` (default
    :data:`COMPILER_OPTIONS`). Works on methods."""
    if fun is None:
        return functools.partial(filter_jit, compiler_options=compiler_options)
    options = COMPILER_OPTIONS if compiler_options is None else compiler_options

    def call(static, dynamic):
        it = iter(dynamic)
        leaves = [next(it) if s is _DYN else s for s in static.leaves]
        args, kwargs = jax.tree.unflatten(static.treedef, leaves)
        return fun(*args, **kwargs)

    # JAX accepts compiler options on the outermost jit only: a call under a trace (inside
    # another jit, grad, vmap, ...) uses the plain jit, which is inlined there anyway. The
    # outermost one is built at the first call, when the backend (its options) is known.
    top = lazy_jit(call, options, static_argnums=0)
    nested = jax.jit(call, static_argnums=0)

    @functools.wraps(fun)
    def wrapper(*args, **kwargs):
        leaves, treedef = jax.tree.flatten((args, kwargs))
        dynamic = [x for x in leaves if _is_array(x)]
        static = _Static(treedef, tuple(_DYN if _is_array(x) else x for x in leaves))
        if any(isinstance(x, jax.core.Tracer) for x in dynamic):
            return nested(static, dynamic)
        try:
            return top(static, dynamic)
        except ValueError as exc:  # under a trace without traced arguments
            if "compiler_options" not in str(exc):
                raise
            return nested(static, dynamic)

    return wrapper


class _Dyn:
    __slots__ = ()

    def __repr__(self):
        return "<traced>"


_DYN = _Dyn()


def trace_once(fn):
    """``fn`` as a nested jit (array leaves traced, the rest static): inside a trace, every
    call with the same shapes reuses ONE jaxpr of ``fn`` instead of running its Python code
    again, and derivatives (JVP, transpose, vmap) are taken of that jaxpr; the lowered program
    holds it once, as a function that XLA inlines."""
    return filter_jit(fn, compiler_options={})
