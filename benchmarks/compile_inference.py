"""Benchmark: compile time of the 2D inverse-problem programs with the fast XLA:CPU options.

The programs of ``inference.forward`` for a 2D cell -- the Jacobian at the root
(``_root_fn``), the sweep's chord corrector (``_chord_fn``) and the warm Newton-Krylov solve
(``_newton_fn``) -- are jitted with ``gasgrain.compilation.jit``, i.e. with
``COMPILER_OPTIONS`` (XLA:CPU's classic emitters). Outside the command line and the tests
(which set ``XLA_FLAGS``) they used to be plain ``jax.jit`` programs, compiled with XLA's
default emitters: that is what a notebook paid. Each program is lowered once and compiled
with both option sets, interleaved, in ONE process with the persistent cache off and no
``XLA_FLAGS``; run time of the compiled programs (best of 5) is reported beside.

    .venv/bin/python benchmarks/compile_inference.py [--cells 24] [--cells-z 8] [--no-write]

Writes ``benchmarks/results/compile_inference.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ["GASGRAIN_NO_CACHE"] = "1"
os.environ.pop("XLA_FLAGS", None)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    ensure_importable, machine_info, machine_markdown, markdown_table, report,
)

ensure_importable()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=24)
    ap.add_argument("--cells-z", type=int, default=8)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)

    import jax
    import numpy as np

    jax.config.update("jax_enable_compilation_cache", False)
    import gasgrain

    gasgrain.enable_float64()
    from gasgrain import solver as S
    from gasgrain.compilation import COMPILER_OPTIONS
    from gasgrain.scenes import couette
    from gasgrain.scenes.couette import model_from_scene, params_from_scene
    from gasgrain.scenes.spec import load_scene
    from inference import forward

    sc = load_scene("microgravity-cell", [f"geometry.cells={args.cells}",
                                          f"geometry.cells_z={args.cells_z}"])
    model, params = model_from_scene(sc), params_from_scene(sc)
    sol = couette.solve_couette(model, params)
    Y, z = sol.Y, sol.z
    be = forward.COUETTE
    fn, kw = be.newton(model)
    lu = jax.jit(lambda Y_, z_, p: S.factor_bordered(
        S.structured_jacobian(fn, Y_, z_, p, kw["pattern"])))(Y, z, params)
    no = np.asarray(False)
    progs = {
        "Jacobian at the root (`_root_fn`)":
            (forward._root_fn(model, "sqrtT_over_dU", be), (params, Y, z)),
        "sweep corrector, chord (`_chord_fn`)":
            (forward._chord_fn(model, be), (params, Y, z, Y, z, lu, no)),
        "warm Newton-Krylov (`_newton_fn`)":
            (forward._newton_fn(model, be), (params, Y, z, Y, z, lu, no, no)),
    }
    default = dict(COMPILER_OPTIONS, xla_cpu_use_fusion_emitters=True)
    rows = []
    for name, (f, a) in progs.items():
        low = f.lower(*a)
        res = {}
        for label, opts in (("default", default), ("fast", dict(COMPILER_OPTIONS))):
            jax.clear_caches()
            t0 = time.perf_counter()
            exe = low.compile(opts)
            tc = time.perf_counter() - t0
            jax.block_until_ready(exe(*a))
            ts = []
            for _ in range(5):
                t0 = time.perf_counter()
                jax.block_until_ready(exe(*a))
                ts.append(time.perf_counter() - t0)
            res[label] = (tc, min(ts))
            print(name, label, res[label], flush=True)
        (cd, rd), (cf, rf) = res["default"], res["fast"]
        rows.append([name, f"{cd:.1f}", f"{cf:.1f}", f"{cd / cf:.2f}x", f"{rd * 1e3:.2f}",
                     f"{rf * 1e3:.2f}"])
    lines = [
        "# Compile time of the 2D inverse-problem programs (fast XLA:CPU options)", "",
        *machine_markdown(machine_info()),
        f"- scene `microgravity-cell`, {args.cells} x {args.cells_z} cells, float64; persistent "
        "cache off, no `XLA_FLAGS`; each program lowered once, then compiled with XLA's "
        "default emitters and with `gasgrain.compilation.COMPILER_OPTIONS` in turn", "",
        *markdown_table(["program", "compile, default [s]", "compile, fast [s]", "speed-up",
                         "run, default [ms]", "run, fast [ms]"], rows),
        "",
        "Run times are at a converged root (the corrector exits after its first residual), "
        "so they compare the programs' fixed costs, not a solve.",
    ]
    report(lines, "compile_inference.md", write=not args.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
