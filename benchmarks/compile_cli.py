"""Benchmark: wall time of ``gasgrain`` commands with a cold and a warm compilation cache.

Measured in ONE run on one machine, as separate processes (what a user waits for):

- ``python -c "import gasgrain"`` (the floor the issue names; since ``import gasgrain``
  loads no JAX, about 0.03 s: Python alone) and ``python -c "import gasgrain.scenes.couette.
  solve, gasgrain.cli.main"`` (the *solve stack*: JAX, equinox, the solvers and the CLI --
  what any solve must import; the floor in the sense of the issue, whose ``import gasgrain``
  loaded all of that);
- ``gasgrain solve microgravity-cell-1d``: cold (empty cache), then warm with other
  ``flow.stokes`` values (run-time values change, the programs do not);
- ``gasgrain solve microgravity-cell`` at 24 x 8 (2D), cold then warm;
- ``gasgrain figure fig2`` on a small grid (two Stokes numbers), cold then warm;
- with ``--before DIR``: the same commands with the code of DIR (no cache: every run compiles).

Ratios are against the imports measured in the same run (best of ``--repeats``); the
machine is shared, so absolute seconds are noise.

    .venv/bin/python benchmarks/compile_cli.py [--before /path/to/old/checkout] [--repeats 3]

Writes ``benchmarks/results/compile_cli.md``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from _common import machine_info, machine_markdown, report  # noqa: E402


SOLVE_1D = ["solve", "microgravity-cell-1d", "--allow-packing"]  # Fig. 2 cell: nu at packing
STACK = "import gasgrain.scenes.couette.solve, gasgrain.cli.main"
SOLVE_2D = ["solve", "microgravity-cell", "--set", "geometry.cells=24", "--set",
            "geometry.cells_z=8"]
FIG2 = ["figure", "fig2", "--set", "geometry.cells=24", "--set", "geometry.cells_z=8",
        "--stokes", "inf", "--stokes", "100"]


def _run(src: Path, argv, cache: Path | None, out: Path) -> tuple[float, str]:
    env = dict(os.environ, PYTHONPATH=str(src), MPLBACKEND="Agg")
    env.pop("XLA_FLAGS", None)
    if cache is None:
        env["GASGRAIN_NO_CACHE"] = "1"
    else:
        env.pop("GASGRAIN_NO_CACHE", None)
        env["GASGRAIN_CACHE_DIR"] = str(cache)
    if isinstance(argv, str):
        cmd = [sys.executable, "-c", argv]
    else:
        cmd = [sys.executable, "-c", "import gasgrain"] if argv is None else \
            [sys.executable, "-m", "gasgrain", *argv, "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3600,
                          cwd=str(out.parent))
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"{cmd} failed:\n{proc.stderr[-2000:]}")
    return wall, proc.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-fig2", action="store_true")
    ap.add_argument("--skip-nocache", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args()
    import jax

    jax.config.update("jax_enable_x64", True)  # gasgrain's default (only for the header)
    info = machine_info()
    tmp = Path(tempfile.mkdtemp(prefix="gasgrain-cli-bench-"))
    out = tmp / "out"
    rows, notes = [], []
    try:
        imp = min(_run(ROOT, None, None, out)[0] for _ in range(a.repeats))
        stack = min(_run(ROOT, STACK, None, out)[0] for _ in range(a.repeats))
        cases = [("solve 1D (64 cells)", SOLVE_1D, "flow.stokes"),
                 ("solve 2D (24 x 8)", SOLVE_2D, "flow.stokes")]
        if not a.skip_fig2:
            cases.append(("figure fig2 (2D 24 x 8, St = inf, 100)", FIG2, None))
        for label, argv, key in cases:
            cache = tmp / f"cache-{len(rows)}"
            cold, err = _run(ROOT, argv + (["--set", f"{key}=50"] if key else []), cache, out)
            noted = "gasgrain: compiling" in err
            warm, warm_noted = [], False
            for r in range(a.repeats):
                extra = ["--set", f"{key}={60 + 17 * r}"] if key else []
                w, err = _run(ROOT, argv + extra, cache, out)
                warm.append(w)
                warm_noted |= "gasgrain: compiling" in err
            nocache = float("nan") if a.skip_nocache else _run(
                ROOT, argv + (["--set", f"{key}=70"] if key else []), None, out)[0]
            before = None
            if a.before is not None:
                before = min(_run(a.before, argv + (["--set", f"{key}={80 + r}"] if key else []),
                                  None, out)[0] for r in range(max(1, a.repeats - 1)))
            entries = len(list(cache.glob("*-cache"))) + len(list(cache.glob("programs/*.xla")))
            rows.append((label, cold, min(warm), nocache, before, entries, noted, warm_noted))
            print(rows[-1], file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load_end = os.getloadavg()
    lines = ["# Wall time of gasgrain commands, cold and warm compilation cache (issue 14)", ""]
    lines += machine_markdown(info)
    lines += [f"- load average at the end: {tuple(round(x, 2) for x in load_end)}",
              f"- best of {a.repeats} (warm runs each with another flow.stokes); separate "
              "processes; XLA_FLAGS unset", "- the machine is shared with other jobs: compare "
              "the ratios of the same run, not the seconds", "",
              f"`python -c \"import gasgrain\"`: **{imp:.2f} s** (loads no JAX)",
              f"`python -c \"{STACK}\"` (the solve stack): **{stack:.2f} s**", ""]
    hdr = ["command", "cold s", "warm s", "warm / import gasgrain", "warm / solve stack",
           "no cache s", "no cache / stack"]
    if a.before is not None:
        hdr += ["before s", "before / stack", "before / warm"]
    hdr += ["cache entries", "note cold", "note warm"]
    lines += ["| " + " | ".join(hdr) + " |", "| :--- " + "| ---: " * (len(hdr) - 1) + "|"]
    for label, cold, warm, nocache, before, entries, noted, warm_noted in rows:
        cells = [label, f"{cold:.2f}", f"{warm:.2f}", f"{warm / imp:.1f}x",
                 f"**{warm / stack:.1f}x**", f"{nocache:.2f}", f"{nocache / stack:.1f}x"]
        if a.before is not None:
            cells += [f"{before:.2f}", f"{before / stack:.1f}x", f"{before / warm:.1f}x"]
        cells += [str(entries), "yes" if noted else "no", "yes" if warm_noted else "no"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *notes]
    report(lines, "compile_cli.md", write=not a.no_write)


if __name__ == "__main__":
    main()
