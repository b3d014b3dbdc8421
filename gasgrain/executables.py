"""Compiled executables kept on disk: a warm run neither compiles nor traces the solvers.

JAX's persistent compilation cache (:mod:`gasgrain.compilation`) removes XLA's compile time
from a second run, but not the Python work before it: JAX keys that cache on the *lowered*
program, so every process still traces the Newton solver (its residual, the coloured Jacobian
assembly, the block factorisation, the line search) and lowers it to StableHLO before it can
look the program up -- about 2 s of the 4 s that a warm ``gasgrain solve`` of the 1D cell spent
beyond its imports on a quiet 2-core machine (``benchmarks/results/compile_cli.md``).

:class:`Program` skips that work. It compiles ``fn`` once per model structure and argument
signature, and, when the compilation cache is on (:func:`gasgrain.compilation.enable_cache`:
the command line; library users opt in with that one call), stores the compiled XLA
executable itself (``jax.experimental.serialize_executable``) under ``<cache dir>/programs``.
A later process whose key matches loads it (milliseconds) and calls it; nothing is traced.

The key of a stored program is a SHA-256 digest of: the program's name and the model
structure it was built for (the caller's ``key``, e.g. :attr:`CouetteModel.structure_key`),
the tree structure, shapes and dtypes of the arguments, the source code of the installed
``gasgrain`` package (every ``.py`` file: any code change is a new key), the versions of
jax and jaxlib, the backend (platform, its version, the device kind), the CPU's instruction
set extensions (an executable compiled for one CPU may not run on another that shares the
home directory), ``XLA_FLAGS``, the compiler options and the float64 switch. Run-time values
(parameters, initial states, tolerances, pseudo time steps) are arguments of the program,
never part of the key, so ``--set flow.stokes=100`` reuses the program of ``flow.stokes=50``.

Custom calls. An executable may call kernels that jaxlib registers with XLA only when a
program using them is first lowered (LAPACK's LU factorisation of the block solver on CPU); a
deserialised executable that calls an unregistered kernel crashes the process. So a program
is stored only when every custom call it makes is a LAPACK kernel, and loading one first
registers jaxlib's LAPACK kernels (what ``jax.export`` does when it deserialises); programs
with any other custom call are kept in memory only. A program is compiled past JAX's own
persistent cache: an executable that JAX served from its cache serialises into one whose
kernels are missing (jax 0.10, XLA:CPU).

Contract: ``fn(*args)`` takes a pytree of arrays (every leaf a JAX or NumPy array) and
returns a ``dict`` of arrays; the program is called with the flattened leaves. A stored
program that cannot be read, loaded or run (truncated, another format, a kernel missing) is
deleted and compiled again; a directory that cannot be written means the program is kept in
memory only. Both are silent: they cost time, never a result.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import platform
import re
import tempfile
from pathlib import Path
from typing import Any, Callable


__all__ = ["Program", "program_dir", "stats"]

_FORMAT = 3  # bump when the stored record changes
_STATS = dict(compiled=0, loaded=0, stored=0, load_failed=0)


def stats() -> dict:
    """Counts of programs compiled, loaded from disk, stored and failed to load (this process)."""
    return dict(_STATS)


def program_dir() -> Path | None:
    """``<cache dir>/programs`` when the compilation cache is on, else ``None``."""
    from .compilation import cache_dir

    base = cache_dir()
    return None if base is None else base / "programs"


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    """SHA-256 of the package's Python sources (paths and contents)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _cpu_features() -> str:
    """The CPU's feature flags (Linux ``/proc/cpuinfo``), else the processor name."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("flags", "Features")):
                    return hashlib.sha256(line.encode()).hexdigest()[:16]
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _environment() -> tuple:
    import jax
    import jaxlib

    from .compilation import COMPILER_OPTIONS

    dev = jax.devices()[0]
    backend = jax.extend.backend.get_backend() if hasattr(jax, "extend") else None
    return (
        _FORMAT, _source_digest(), jax.__version__, jaxlib.__version__, dev.platform,
        getattr(dev, "device_kind", ""), getattr(backend, "platform_version", ""),
        _cpu_features(), os.environ.get("XLA_FLAGS", ""), sorted(COMPILER_OPTIONS.items()),
        bool(jax.config.jax_enable_x64), len(jax.devices()),
    )


def _signature(leaves, treedef) -> tuple:
    import numpy as np

    def dtype(x):
        return np.dtype(x.dtype).str if hasattr(x, "dtype") else np.asarray(x).dtype.str

    return (str(treedef), tuple((tuple(np.shape(x)), dtype(x)) for x in leaves))


class Program:
    """``fn`` compiled once per argument signature, served from memory, then from disk.

    Parameters
    ----------
    name : str
        What the program is (part of the key; e.g. ``"couette.newton"``).
    fn : callable
        ``fn(*args) -> dict[str, Array]``, jittable; every leaf of ``args`` an array.
    key : hashable
        The static structure ``fn`` closes over (its ``repr`` goes into the disk key, so it
        must be deterministic: tuples of numbers, strings, frozen dataclasses).
    compiler_options : dict, optional
        XLA options (default :data:`gasgrain.compilation.COMPILER_OPTIONS`).
    """

    def __init__(self, name: str, fn: Callable[..., dict], key: Any,
                 compiler_options: dict | None = None):
        from .compilation import COMPILER_OPTIONS

        self.name, self.fn, self.key = name, fn, key
        self.options = dict(COMPILER_OPTIONS if compiler_options is None else compiler_options)
        self._memory: dict[tuple, tuple] = {}
        self._loaded: set[tuple] = set()  # signatures served from disk (not yet run)

    def __call__(self, *args) -> dict:
        """Run the program (under a JAX trace: ``fn`` itself, traced inline)."""
        import jax

        leaves, treedef = jax.tree.flatten(args)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return self.fn(*args)
        exe, names = self._entry(leaves, treedef)
        sig = _signature(leaves, treedef) if self._loaded else None
        try:
            out = exe(*leaves)
            if sig in self._loaded:  # first run of a stored program: errors surface here
                jax.block_until_ready(out)
                self._loaded.discard(sig)
        except jax.errors.JaxRuntimeError:
            if sig not in self._loaded:
                raise
            # a stored program that does not run here: drop it, compile, run again
            self._loaded.discard(sig)
            _STATS["load_failed"] += 1
            self._discard(sig)
            exe, names = self._memory[sig] = self._compile_and_store(sig, treedef, leaves)
            out = exe(*leaves)
        return dict(zip(names, out))

    def prepare(self, *args) -> None:
        """Compile (or load) the program for arguments like ``args`` without running it."""
        import jax

        leaves, treedef = jax.tree.flatten(args)
        self._entry(leaves, treedef)

    def _entry(self, leaves, treedef):
        sig = _signature(leaves, treedef)
        entry = self._memory.get(sig)
        if entry is None:
            entry = self._memory[sig] = self._load_or_compile(sig, treedef, leaves)
        return entry

    # --- compile, store, load --------------------------------------------------------------
    def _digest(self, sig) -> str:
        blob = repr((self.name, self.key, sig, _environment())).encode()
        return hashlib.sha256(blob).hexdigest()

    def _compile(self, treedef, leaves):
        import jax

        names: list[str] = []

        def flat(*xs):
            out = self.fn(*jax.tree.unflatten(treedef, xs))
            names[:] = sorted(out)
            return tuple(out[k] for k in names)

        from .compilation import note_compilation

        from .solver._jit import options_for

        options = options_for(jax.default_backend(), self.options)
        lowered = jax.jit(flat, compiler_options=options or None).lower(*leaves)
        note_compilation()
        with _past_jax_cache() as fresh:
            exe = lowered.compile()
        _STATS["compiled"] += 1
        return exe, tuple(names), fresh

    def _path(self, sig) -> Path | None:
        folder = program_dir()
        return None if folder is None else folder / f"{self._digest(sig)}.xla"

    def _discard(self, sig) -> None:
        path = self._path(sig)
        if path is not None:
            try:
                path.unlink()
            except OSError:
                pass

    def _compile_and_store(self, sig, treedef, leaves):
        exe, names, fresh = self._compile(treedef, leaves)
        path = self._path(sig)
        if path is not None and fresh:
            _store(path, exe, names)
        return exe, names

    def _load_or_compile(self, sig, treedef, leaves):
        path = self._path(sig)
        if path is not None and path.is_file():
            loaded = _load(path)
            if loaded is not None:
                self._loaded.add(sig)
                return loaded
        return self._compile_and_store(sig, treedef, leaves)


class _past_jax_cache:
    """Context in which ``compile()`` bypasses JAX's persistent cache (``as fresh``: whether
    that could be arranged). An executable that JAX served from its cache serialises into one
    whose kernels are missing (jax 0.10, XLA:CPU: "Function ... not found" when the stored
    copy runs), so only freshly compiled executables are stored. JAX decides whether to use
    its cache once per process; ``reset_cache`` makes it decide again (as
    :func:`gasgrain.compilation.enable_cache` does when the folder moves)."""

    def __enter__(self) -> bool:
        import jax

        self.previous = bool(jax.config.jax_enable_compilation_cache)
        self.reset = None
        try:
            from jax._src.compilation_cache import is_persistent_cache_enabled, reset_cache
        except ImportError:
            return not _jax_cache_on()
        if not is_persistent_cache_enabled():
            return True
        jax.config.update("jax_enable_compilation_cache", False)
        reset_cache()
        self.reset = reset_cache
        return True

    def __exit__(self, *exc) -> None:
        import jax

        if self.reset is not None:
            jax.config.update("jax_enable_compilation_cache", self.previous)
            self.reset()


def _jax_cache_on() -> bool:
    import jax

    return bool(jax.config.jax_enable_compilation_cache
                and jax.config.jax_compilation_cache_dir)


def _custom_calls(exe) -> set[str]:
    return set(re.findall(r'custom_call_target="([^"]+)"', exe.as_text()))


def _storable(targets) -> bool:
    return all(t.startswith("lapack_") for t in targets)


def _register_kernels(targets) -> bool:
    """Register jaxlib's LAPACK kernels before a stored program that calls them runs."""
    if not targets:
        return True
    try:
        from jax._src.lax import linalg

        linalg.initialize_lapack()
    except Exception:
        return False
    return True


def _load(path: Path):
    from jax.experimental import serialize_executable as se

    try:
        with open(path, "rb") as f:
            payload, in_tree, out_tree, names, targets = pickle.load(f)
        if not (_storable(targets) and _register_kernels(targets)):
            raise RuntimeError("custom calls that cannot be registered")
        exe = se.deserialize_and_load(payload, in_tree, out_tree)
    except Exception:  # unreadable or incompatible: compile again
        _STATS["load_failed"] += 1
        try:
            path.unlink()
        except OSError:
            pass
        return None
    _STATS["loaded"] += 1
    return exe, tuple(names)


def _store(path: Path, exe, names) -> None:
    from jax.experimental import serialize_executable as se

    try:
        targets = _custom_calls(exe)
        if not _storable(targets):
            return
        payload, in_tree, out_tree = se.serialize(exe)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".xla")
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump((payload, in_tree, out_tree, list(names), sorted(targets)), f,
                            protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
    except Exception:  # unwritable or not serialisable: the program stays in memory only
        return
    _STATS["stored"] += 1
