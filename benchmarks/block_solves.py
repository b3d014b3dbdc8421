"""Benchmark: the cost of one Newton step of the 1D cell, and what the prefix-scan block
solves changed (issue 14: "a 1D step costs 10-20x what a residual evaluation, a coloured
Jacobian and a block-tridiagonal factorisation need").

Measured in ONE run, interleaved (``a, b, a, b, ...``), for the 1D cell at n cells
(``microgravity-cell-1d`` at the well-behaved point of ``couette_1d.py``):

- the pieces of one step, each compiled alone: residual evaluation, coloured Jacobian
  assembly (``value_and_structured_jacobian``), bordered factorisation and one solve;
- the full structured Newton solve (same guess, same steps) with the block solves of
  :mod:`gasgrain.solver.block_tridiagonal` as sequential LU sweeps (the default,
  ``SMALL_BLOCK = 0``) and with the opt-in small-block path (explicit inverses and parallel
  prefix-scan substitutions, ``SMALL_BLOCK = 8``), in microseconds per step and cell, and
  the compile time of each;
- the dense-Newton baseline (``linear_solver="dense"``) at n = 512.

    .venv/bin/python benchmarks/block_solves.py [--cells 64 256 512 2048] [--no-write]

Writes ``benchmarks/results/block_solves.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    best_of_interleaved, compile_aot, ensure_importable, machine_info, machine_markdown,
    markdown_table, progress, report,
)

ensure_importable()
import gasgrain  # noqa: E402

gasgrain.enable_float64()
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from gasgrain.scenes.couette import make_residual, model_from_scene, params_from_scene  # noqa: E402
from gasgrain.scenes.couette import solve as couette_solve  # noqa: E402
from gasgrain.scenes.spec import load_scene  # noqa: E402
from gasgrain.solver import block_tridiagonal as bt  # noqa: E402
from gasgrain.solver import factor_bordered, solve_structured  # noqa: E402
from gasgrain.solver.structured_jacobian import value_and_structured_jacobian  # noqa: E402


POINT = ("material.g0=torquato", "flow.nu_mean=0.3", "numerics.tol=1e-8")


def build(n):
    sc = load_scene("microgravity-cell-1d", [f"geometry.cells={n}", *POINT])
    return model_from_scene(sc), params_from_scene(sc)


class _path:
    """Trace with the sequential LU sweeps (``SMALL_BLOCK = 0``, the default) or the prefix
    scans (``SMALL_BLOCK = 8``); JAX's trace caches are cleared on entry and exit, since the
    nested jits of the solver would otherwise reuse a trace of the other path."""

    def __init__(self, sequential):
        self.sequential = sequential

    def __enter__(self):
        self.saved = bt.SMALL_BLOCK
        jax.clear_caches()
        bt.SMALL_BLOCK = 0 if self.sequential else 8

    def __exit__(self, *exc):
        bt.SMALL_BLOCK = self.saved
        jax.clear_caches()


def compiled_newton(model, args, sequential):
    fn = make_residual(model)
    kw = dict(couette_solve._solver_kwargs(model))
    kw.pop("ptc_dt0")

    def run(params, Y0, z0):
        return solve_structured(fn, Y0, z0, params, ptc_dt0=couette_solve.PTC_DT0, **kw)

    with _path(sequential):
        return compile_aot(jax.jit(run), *args)


def pieces(model, params, Y, z, sequential):
    fn = make_residual(model)
    with _path(sequential):
        res = compile_aot(jax.jit(lambda Y, z, p: fn(Y, z, p)), Y, z, params)[0]
        jac = compile_aot(jax.jit(lambda Y, z, p: value_and_structured_jacobian(fn, Y, z, p)),
                          Y, z, params)[0]
        J = jac(Y, z, params)[1]
        F = res(Y, z, params)
        fac = compile_aot(jax.jit(factor_bordered), J)[0]
        lu = fac(J)
        sol = compile_aot(jax.jit(lambda lu, a, b: lu.solve(a, b)), lu, *F)[0]
    return dict(residual=lambda: res(Y, z, params), jacobian=lambda: jac(Y, z, params),
                factor=lambda: fac(J), solve=lambda: sol(lu, *F))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[64, 256, 512, 2048])
    ap.add_argument("--dense-at", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    info = machine_info()
    rows_step, rows_parts, dense_row = [], [], None
    for n in a.cells:
        model, params = build(n)
        Y0, z0 = jax.jit(lambda p, model=model: couette_solve.initial_guess(model, p))(params)
        new, t_new = compiled_newton(model, (params, Y0, z0), sequential=False)
        old, t_old = compiled_newton(model, (params, Y0, z0), sequential=True)
        fns = {"prefix": lambda: new(params, Y0, z0), "sequential": lambda: old(params, Y0, z0)}
        if n == a.dense_at:
            kw = dict(couette_solve._solver_kwargs(model))
            kw.pop("ptc_dt0")
            fn = make_residual(model)
            dense, _ = compile_aot(jax.jit(lambda p, Y, z: solve_structured(
                fn, Y, z, p, ptc_dt0=couette_solve.PTC_DT0, linear_solver="dense", **kw)),
                params, Y0, z0)
            fns["dense"] = lambda: dense(params, Y0, z0)
        t = best_of_interleaved(fns, k=a.repeats, budget_s=60.0)
        s_new, s_old = t["prefix"].out, t["sequential"].out
        steps = int(s_new.steps)
        assert int(s_old.steps) == steps, (int(s_old.steps), steps)
        dY = float(jnp.max(jnp.abs(s_new.Y - s_old.Y)))
        us = lambda T: 1e6 * T.best / (steps * n)  # noqa: E731
        rows_step.append([n, steps, f"{1e3 * t['sequential'].best:.2f}",
                          f"{1e3 * t['prefix'].best:.2f}",
                          f"{t['sequential'].best / t['prefix'].best:.2f}",
                          f"{us(t['sequential']):.2f}", f"{us(t['prefix']):.2f}",
                          f"{t_old:.1f}", f"{t_new:.1f}", f"{dY:.1e}"])
        if "dense" in t:
            dense_row = [n, f"{1e3 * t['dense'].best:.1f}", f"{1e3 * t['prefix'].best:.2f}",
                         f"{t['dense'].best / t['prefix'].best:.0f}",
                         f"{t['dense'].best / t['sequential'].best:.0f}"]
        Y, z = s_new.Y, s_new.z
        pn, po = pieces(model, params, Y, z, False), pieces(model, params, Y, z, True)
        tp = best_of_interleaved({**{f"new {k}": f for k, f in pn.items()},
                                  **{f"old {k}": f for k, f in po.items()}},
                                 k=a.repeats * 3, budget_s=30.0)
        us_p = {k: 1e6 * v.best for k, v in tp.items()}
        step_new = 1e6 * t["prefix"].best / steps
        step_old = 1e6 * t["sequential"].best / steps
        parts_new = us_p["new jacobian"] + us_p["new factor"] + us_p["new solve"]
        parts_old = us_p["old jacobian"] + us_p["old factor"] + us_p["old solve"]
        rows_parts.append([n, f"{us_p['new residual']:.0f}", f"{us_p['new jacobian']:.0f}",
                           f"{us_p['old factor']:.0f}", f"{us_p['new factor']:.0f}",
                           f"{us_p['old solve']:.0f}", f"{us_p['new solve']:.0f}",
                           f"{step_old:.0f} / {parts_old:.0f} = {step_old / parts_old:.1f}",
                           f"{step_new:.0f} / {parts_new:.0f} = {step_new / parts_new:.1f}"])
        progress(f"n={n}: {rows_step[-1]}")
    import os

    load_end = os.getloadavg()
    lines = ["# One Newton step of the 1D cell: prefix-scan vs sequential block solves", "",
             "Generated by `benchmarks/block_solves.py`; all numbers from one run, interleaved.",
             "", *machine_markdown(info),
             f"- load average at the end: {tuple(round(x, 2) for x in load_end)}",
             f"- scene `microgravity-cell-1d` with `{' '.join(POINT)}`, float64; best of "
             f"{a.repeats} interleaved calls of ahead-of-time compiled programs", "",
             "## Full structured Newton solve (same guess, same steps)", "",
             *markdown_table(["n", "steps", "sequential [ms]", "prefix scan [ms]", "speed-up",
                             "us/(step cell) seq.", "us/(step cell) prefix",
                             "compile s seq.", "compile s prefix", "max |dY|"], rows_step), "",
             "## Pieces of one step [us] (each compiled alone, at the root)", "",
             *markdown_table(["n", "residual", "coloured Jacobian", "factor seq.",
                             "factor prefix", "solve seq.", "solve prefix",
                             "step / (Jacobian + factor + solve), seq.",
                             "same, prefix"], rows_parts), ""]
    if dense_row is not None:
        lines += ["## Dense Newton baseline (jacfwd + LU)", "",
                  *markdown_table(["n", "dense [ms]", "structured [ms]", "dense / structured",
                                  "dense / structured (sequential sweeps)"], [dense_row]), ""]
    report(lines, "block_solves.md", write=not a.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
