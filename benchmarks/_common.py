"""Shared helpers of the benchmark scripts: machine record, timing, tables, safe writing.

Timing conventions (every gasgrain benchmark):

* **compile** is measured separately, ahead of time: ``jitted.lower(*args).compile()``
  (:func:`compile_aot`); run times never include tracing or compilation;
* **run** is the *best of k* wall times of the compiled executable, each call ending in
  ``jax.block_until_ready`` (:func:`best_of`); ``k`` stops early once a time budget is spent,
  so slow baselines get at least one timed call and fast cases up to ``k``;
* the machine, CPU, jax version, default dtype, ``XLA_FLAGS``, date and load average are
  recorded with every result (:func:`machine_info`), since ratios are only meaningful
  between numbers measured in the same run on the same machine.

Not a test module and not part of the package: benchmark scripts import it as
``from _common import ...`` (the scripts' folder is on ``sys.path`` when run as scripts).
"""

from __future__ import annotations

import dataclasses
import datetime
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp


ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "benchmarks" / "results"

_T_START = time.perf_counter()


def cpu_name() -> str:
    """CPU model from ``/proc/cpuinfo`` (Linux), else :func:`platform.processor`."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    """What a benchmark result must be stored with (all values are strings or numbers)."""
    dev = jax.devices()[0]
    try:
        import jaxlib

        jaxlib_version = jaxlib.__version__
    except (ImportError, AttributeError):  # pragma: no cover
        jaxlib_version = "unknown"
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M:%S"),
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "logical_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": jaxlib_version,
        "device": f"{dev.platform} ({dev.device_kind})",
        "x64": bool(jax.config.jax_enable_x64),
        "default_dtype": str(jnp.zeros(()).dtype),
        "xla_flags": os.environ.get("XLA_FLAGS", "") or "(default)",
        "load_avg": tuple(round(x, 2) for x in load),
    }


def machine_markdown(info: dict[str, Any]) -> list[str]:
    """Bullet lines of :func:`machine_info` for a results file."""
    return [
        f"- date: {info['date']}",
        f"- machine: {info['cpu']}, {info['logical_cpus']} logical CPUs; {info['platform']}",
        f"- jax {info['jax']} (jaxlib {info['jaxlib']}), Python {info['python']}, device "
        f"{info['device']}",
        f"- default dtype {info['default_dtype']} (x64 = {info['x64']}); XLA_FLAGS = "
        f"`{info['xla_flags']}`",
        f"- load average (1, 5, 15 min) at the start: {info['load_avg']}",
    ]


def compile_aot(jitted, *args, **kwargs):
    """Ahead-of-time compile ``jitted`` (a ``jax.jit`` function) for these arguments.

    Returns ``(compiled, seconds)``; ``seconds`` covers tracing, lowering and XLA compilation.
    """
    t0 = time.perf_counter()
    compiled = jitted.lower(*args, **kwargs).compile()
    return compiled, time.perf_counter() - t0


@dataclasses.dataclass(frozen=True)
class Timing:
    """Wall times [s] of ``reps`` calls: ``best`` (reported), ``median``, and the last output."""

    best: float
    median: float
    reps: int
    out: Any = None


def best_of(fn: Callable[[], Any], k: int = 5, budget_s: float = 10.0) -> Timing:
    """Best of up to ``k`` timed calls of ``fn()`` (each ended by ``block_until_ready``).

    Stops after the first call whose cumulative time exceeds ``budget_s`` (at least one
    call). ``fn`` should call an already compiled function; nothing here warms it up.
    """
    times, out = [], None
    for _ in range(max(1, int(k))):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
        if sum(times) > budget_s:
            break
    return Timing(best=min(times), median=statistics.median(times), reps=len(times), out=out)


def best_of_interleaved(fns: dict[str, Callable[[], Any]], k: int = 5,
                        budget_s: float = 10.0) -> dict[str, Timing]:
    """:func:`best_of` for several functions called in turn (``a, b, a, b, ...``), so that a
    ratio between them is not biased by a change of machine load between two blocks."""
    times = {name: [] for name in fns}
    outs = {}
    for _ in range(max(1, int(k))):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            outs[name] = jax.block_until_ready(fn())
            times[name].append(time.perf_counter() - t0)
        if sum(map(sum, times.values())) > budget_s:
            break
    return {name: Timing(best=min(t), median=statistics.median(t), reps=len(t), out=outs[name])
            for name, t in times.items()}


def progress(msg: str) -> None:
    """One progress line, prefixed by the seconds since this module was imported."""
    print(f"[{time.perf_counter() - _T_START:7.1f} s] {msg}", flush=True)


def fmt(x: float | None, spec: str = ".3g") -> str:
    """Format a number for a table; ``None``/NaN as ``n/a``."""
    if x is None:
        return "n/a"
    try:
        if x != x:  # NaN
            return "n/a"
    except TypeError:
        return str(x)
    return format(x, spec)


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]],
                   align: str | None = None) -> list[str]:
    """Lines of a GitHub markdown table; ``align`` is one character per column, ``l`` or
    ``r`` (default: first column left, the rest right)."""
    if align is None:
        align = "l" + "r" * (len(headers) - 1)
    if len(align) != len(headers) or any(len(r) != len(headers) for r in rows):
        raise ValueError("every row and the alignment need one entry per header")
    sep = ["---:" if a == "r" else ":---" for a in align]
    out = ["| " + " | ".join(headers) + " |", "| " + " | ".join(sep) + " |"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def met(value: float | None, target: float, higher_is_better: bool) -> str:
    """``met`` / ``NOT met`` / ``n/a`` for a measured ``value`` against ``target``."""
    if value is None or value != value:
        return "n/a"
    ok = value >= target if higher_is_better else value <= target
    return "met" if ok else "NOT met"


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def report(lines: Sequence[str], name: str, write: bool = True) -> str:
    """Join ``lines`` into the report text, print it and, if ``write``, write it atomically
    to ``benchmarks/results/<name>``; returns the text."""
    text = "\n".join(lines) + "\n"
    print(text)
    if write:
        write_text_atomic(RESULTS_DIR / name, text)
    return text


def ensure_importable() -> None:
    """Put the repository root on ``sys.path`` (scripts run as ``python benchmarks/x.py``)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import jax

    # float64, explicitly (import gasgrain no longer changes the JAX configuration)
    jax.config.update("jax_enable_x64", True)
