"""Persistent compilation cache: compile a model structure once, reuse it in every later run.

A steady solve of the 1D cell takes a tenth of a second; compiling its Newton solver takes
seconds. JAX can keep compiled XLA executables on disk (its *persistent compilation cache*,
keyed on the lowered program, the compile options, the XLA flags and the jax/jaxlib versions),
so a later process that traces the same program loads it instead of compiling it. The solvers
of :mod:`gasgrain.solver` take every run-time value (scene parameters, tolerances, pseudo time
steps) as a traced argument, so the programs, and hence the cache keys, depend only on the
model *structure* (grid sizes, effects, closures): ``--set flow.stokes=100`` reuses the
program of ``flow.stokes=50``; ``--set geometry.cells=128`` or an effect switched off compiles
a new one.

- :func:`enable_cache` switches the cache on (the ``gasgrain`` command line does so at start;
  library users opt in with one call). Where: ``$GASGRAIN_CACHE_DIR`` if set, else
  ``$XDG_CACHE_HOME/gasgrain/jax`` (``~/.cache/gasgrain/jax``; ``%LOCALAPPDATA%`` on
  Windows). ``GASGRAIN_NO_CACHE=1`` turns it off. A directory that cannot be created or
  written degrades to no cache with one warning line on stderr, never a failure.
- :func:`clear_cache` deletes the cached programs (or delete the directory by hand).
- :func:`announce_compilation` prints, once per process and only if something is actually
  compiled, ``gasgrain: compiling <what> ...`` on stderr before the first compilation; a run
  served entirely from the cache prints nothing. It is driven by JAX's own record of a
  persistent-cache miss (the ``PERSISTENT COMPILATION CACHE MISS`` debug record of
  ``jax._src.compiler``, emitted after the cache lookup and before XLA is called), which JAX
  emits for every compilation that goes through the cache machinery, also when no cache
  directory is set.

The cache is trusted code: do not point ``GASGRAIN_CACHE_DIR`` at a directory that others can
write (JAX's documentation of ``jax.config.jax_compilation_cache_dir``).
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
import tempfile
from pathlib import Path

from .solver._jit import COMPILER_OPTIONS as _SOLVER_COMPILER_OPTIONS
from .solver._jit import lazy_jit, options_for


__all__ = [
    "COMPILER_OPTIONS",
    "ENV_CACHE_DIR",
    "ENV_NO_CACHE",
    "announce_compilation",
    "cache_dir",
    "cache_disabled_by_env",
    "clear_cache",
    "default_cache_dir",
    "describe",
    "enable_cache",
    "jit",
    "note_compilation",
    "use_fast_xla_flags",
]

ENV_CACHE_DIR = "GASGRAIN_CACHE_DIR"
ENV_NO_CACHE = "GASGRAIN_NO_CACHE"

#: XLA options the solvers compile with (``gasgrain.solver._jit``): XLA:CPU's classic LLVM
#: emitters, which compile these programs about 1.7x faster than its MLIR fusion emitters,
#: and LLVM's optimisation level 1 (8-14 % less compile time than XLA's default 3, solves
#: within 4 %; ``benchmarks/results/compile_stages.md``). The level is applied on the CPU
#: only (:func:`gasgrain.solver._jit.options_for`).
COMPILER_OPTIONS = dict(_SOLVER_COMPILER_OPTIONS)

_MISS_PREFIX = "PERSISTENT COMPILATION CACHE MISS"
_COMPILER_LOGGER = "jax._src.compiler"

_state = dict(dir=None, what=None, announced=False, handler=None, stream=None)


def default_cache_dir() -> Path:
    """The cache directory used by :func:`enable_cache` when no path is given:
    ``$GASGRAIN_CACHE_DIR``, else the per-user cache folder + ``gasgrain/jax``."""
    env = os.environ.get(ENV_CACHE_DIR)
    if env:
        return Path(env).expanduser()
    if sys.platform.startswith("win"):
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "gasgrain" / "jax"


def cache_disabled_by_env() -> bool:
    """True when ``GASGRAIN_NO_CACHE`` is set to anything but ``""``, ``0``, ``false``, ``no``."""
    return os.environ.get(ENV_NO_CACHE, "").strip().lower() not in ("", "0", "false", "no")


def cache_dir() -> Path | None:
    """The directory the cache of this process writes to, or ``None`` when it is off."""
    return _state["dir"]


def _writable(path: Path) -> str | None:
    """``None`` if ``path`` can be created and written, else the reason (one line)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as exc:
        return f"{type(exc).__name__}: {exc.strerror or exc}"
    return None


def enable_cache(path: str | os.PathLike | None = None, *, quiet: bool = False) -> Path | None:
    """Switch JAX's persistent compilation cache on for this process.

    Parameters
    ----------
    path : path-like, optional
        Cache directory; default :func:`default_cache_dir` (``$GASGRAIN_CACHE_DIR`` or the
        per-user cache folder).
    quiet : bool
        Do not print the warning line when the directory is unusable.

    Returns
    -------
    Path or None
        The directory in use, or ``None`` when the cache stays off (``GASGRAIN_NO_CACHE`` set,
        or the directory cannot be written: then one warning line goes to stderr and
        everything runs as before, compiling in every process).

    Every program is cached, however short its compilation (so that a warm run compiles
    nothing at all). Call it before the first solve; calling it again is harmless.
    """
    if cache_disabled_by_env():
        return None
    target = Path(path).expanduser() if path is not None else default_cache_dir()
    target = target.absolute()
    if _state["dir"] == target:
        return target
    why = _writable(target)
    if why is not None:
        if not quiet:
            print(f"gasgrain: warning: compilation cache directory {target} is not usable "
                  f"({why}); running without a cache (set {ENV_CACHE_DIR} to move it)",
                  file=sys.stderr)
        return None
    import jax

    if _state["dir"] is not None:  # moving an active cache: JAX initialises it only once
        from jax._src import compilation_cache as _cc

        _cc.reset_cache()
    jax.config.update("jax_compilation_cache_dir", str(target))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _state["dir"] = target
    return target


def clear_cache(path: str | os.PathLike | None = None) -> Path:
    """Delete the cached programs in ``path`` (default :func:`default_cache_dir`); returns it."""
    target = Path(path).expanduser() if path is not None else default_cache_dir()
    if target.is_dir():
        shutil.rmtree(target)
    return target


def describe(what: str) -> None:
    """Name what the next compilation builds (used in the note of
    :func:`announce_compilation`, e.g. ``"the 1D solver of microgravity-cell-1d"``)."""
    _state["what"] = what


def note_compilation() -> None:
    """Print the compile note now, if :func:`announce_compilation` armed it and it has not
    been printed (used by :mod:`gasgrain.executables`, whose compilations bypass JAX's cache
    and so its cache-miss record)."""
    if _state["handler"] is None or _state["announced"]:
        return
    _state["announced"] = True
    what = _state["what"] or "the JAX programs of this run"
    where = _state["dir"]
    tail = (f"a one-time cost: later runs reuse it from the cache in {where}"
            if where is not None else
            "the compilation cache is off, so every run compiles again")
    try:
        print(f"gasgrain: compiling {what} ({tail})", file=_state["stream"] or sys.stderr,
              flush=True)
    except Exception:  # never let a note break a compilation
        pass


class _MissHandler(logging.Handler):
    """Prints the compile note at the first persistent-cache miss of the process."""

    def emit(self, record: logging.LogRecord) -> None:
        if str(record.msg).startswith(_MISS_PREFIX):
            note_compilation()


def announce_compilation(what: str | None = None, stream=None) -> None:
    """Print ``gasgrain: compiling <what> (...)`` once, before the first compilation of this
    process that the persistent cache cannot serve; nothing when every program is a cache hit.

    Idempotent; ``what`` may be refined later with :func:`describe`.
    """
    if what is not None:
        _state["what"] = what
    _state["stream"] = stream
    if _state["handler"] is not None:
        return
    logger = logging.getLogger(_COMPILER_LOGGER)
    handler = _MissHandler(level=logging.DEBUG)
    logger.addHandler(handler)
    # the miss record is emitted at DEBUG; records below a handler's level on the ancestors
    # ('jax', root) are still dropped there, so this prints nothing else
    if logger.getEffectiveLevel() > logging.DEBUG:
        logger.setLevel(logging.DEBUG)
    _state["handler"] = handler


def jit(fun=None, **kwargs):
    """``jax.jit`` with :data:`COMPILER_OPTIONS` (for the outermost jit of a program that
    calls the solvers: JAX takes compiler options from the outermost jit only)."""
    if fun is None:
        return lambda f: jit(f, **kwargs)
    options = {**COMPILER_OPTIONS, **(kwargs.pop("compiler_options", None) or {})}
    return lazy_jit(fun, options, **kwargs)


def _cpu_only() -> bool:
    """Whether JAX can only run on the CPU here: ``JAX_PLATFORMS=cpu``, or no accelerator
    plugin (CUDA, ROCm: ``jax_plugins`` entry points; TPU: ``libtpu``) is installed."""
    import importlib.metadata
    import importlib.util

    if os.environ.get("JAX_PLATFORMS", "").strip().lower() == "cpu":
        return True
    try:
        plugins = importlib.metadata.entry_points(group="jax_plugins")
    except Exception:  # a broken distribution's metadata: assume an accelerator
        return False
    return not plugins and importlib.util.find_spec("libtpu") is None


def use_fast_xla_flags() -> None:
    """Put :data:`COMPILER_OPTIONS` into ``XLA_FLAGS`` (every program of the process then
    compiles with them) unless the user set them there. Effective only before JAX starts its
    backend (the command line calls it first thing), so the platform is not known yet: where
    an accelerator plugin is installed (and ``JAX_PLATFORMS`` is not ``cpu``) the CPU-only
    options are left out."""
    flags = os.environ.get("XLA_FLAGS", "")
    options = COMPILER_OPTIONS if _cpu_only() else options_for("accelerator")
    extra = [f"--{k}={str(v).lower()}" for k, v in options.items() if k not in flags]
    if extra:
        os.environ["XLA_FLAGS"] = " ".join([flags, *extra]).strip()
