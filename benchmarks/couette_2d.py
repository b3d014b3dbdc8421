"""Benchmark: the 2D (r, z) Couette cell (issue 4) on grids nr x nz.

For each grid, in one run on one device: compile time (ahead of time), solve time from the
default guess (median of ``--repeats`` after compilation, each ending in
``block_until_ready``), Newton steps, final scaled residual, the cost of one Jacobian assembly
(``3 M + 2`` coloured JVPs, ``M = 3 (nz + 2) + 1``) and of one block-tridiagonal
factorisation, and the reverse-mode gradient of a scalar loss (mean depth-averaged sqrt(T))
w.r.t. all parameters by implicit differentiation (same factorisation, transposed). GMRES is
not used (exact block-tridiagonal LU across r of dense z-blocks), so GMRES counts are 0.

Work-precision: for every grid, the error of two observables (the cell-mean sqrt(T)/dU and the
inner-wall torque) against the finest grid of the run, against solve time; written as a PNG.

Baselines in the same run: the dense-Jacobian Newton of ``gasgrain.solver`` (``jax.jacfwd`` +
LU) on the smallest grid. The Peaceman-Rachford ADI pseudo-time baseline of P1 is NOT
implemented yet (see the results file).

Usage: ``python benchmarks/couette_2d.py [--grids 16 32 64] [--repeats 3] [--dry]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import gasgrain  # noqa: F401  (float64)
import jax
import jax.numpy as jnp
import numpy as np

from gasgrain import solver as S
from gasgrain.scenes import couette2d as c2
from gasgrain.scenes.couette2d_balances import balances
from gasgrain.scenes.couette2d_model import model2d_from_scene, params2d_from_scene
from gasgrain.scenes.couette2d_residual import make_residual
from gasgrain.scenes.spec import load_scene


def _timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def bench_grid(n, args):
    ov = ["geometry.dimensions=2", f"geometry.cells={n}", f"geometry.cells_z={n}"]
    if args.dry:
        ov += ["flow.stokes=inf"]
    sc = load_scene("microgravity-cell", ov + list(args.set))
    model, params = model2d_from_scene(sc), params2d_from_scene(sc)
    fn, run, guess = c2._compiled(model)
    Y0, z0 = guess(params)
    dt0 = jnp.asarray(c2.PTC_DT0)
    t0 = time.perf_counter()
    run.lower(params, Y0, z0, dt0).compile()
    compile_s = time.perf_counter() - t0
    solve_s, sol = _timed(lambda: run(params, Y0, z0, dt0), args.repeats)
    ok = bool(sol.result == S.RESULTS.successful)
    row = dict(grid=f"{n}x{n}", M=model.block_size, compile_s=compile_s, solve_s=solve_s,
               newton=int(sol.steps), ok=ok, residual=float(sol.residual_norm))
    jac = jax.jit(lambda Y, z, p: S.value_and_structured_jacobian(fn, Y, z, p)[1])
    jac(sol.Y, sol.z, params)
    row["jacobian_s"], J = _timed(lambda: jac(sol.Y, sol.z, params), args.repeats)
    fac = jax.jit(S.factor_bordered)
    fac(J)
    row["factor_s"], _ = _timed(lambda: fac(J), args.repeats)
    fres = jax.jit(fn)
    fres(sol.Y, sol.z, params)
    row["residual_s"], _ = _timed(lambda: fres(sol.Y, sol.z, params), args.repeats)

    def loss(p):
        Y, z = S.implicit_root(fn, sol.Y, sol.z, p)
        obs = c2.observables(model, p, Y, z)
        return jnp.mean(obs["sqrtT_over_dU"])

    g = jax.jit(jax.grad(loss))
    g(params)
    row["grad_s"], _ = _timed(lambda: g(params), args.repeats)
    if ok:
        obs = c2.observables(model, params, sol.Y, sol.z)
        b = balances(sol.Y, sol.z, params, model)
        row["mean_sqrtT"] = float(jnp.mean(obs["sqrtT_over_dU"]))
        row["torque_inner"] = float(b["torque_inner"])
        row["torque_rel"] = float(b["torque_imbalance_rel"])
        row["power_rel"] = float(b["power_imbalance_rel"])
    if n == min(args.grids) and model.block_size * (n + 2) <= 1500:
        kw = dict(c2._solver_kwargs(model), linear_solver="dense")
        dense = jax.jit(lambda p, Y, z: S.solve_structured(fn, Y, z, p, **kw))
        dense(params, Y0, z0)
        row["dense_solve_s"], _ = _timed(lambda: dense(params, Y0, z0), 1)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grids", type=int, nargs="+", default=[16, 32, 64])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dry", action="store_true", help="St = inf (no gas)")
    ap.add_argument("--set", nargs="*", default=[], help="extra scene overrides")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "couette_2d.md"))
    args = ap.parse_args()
    rows = []
    for n in args.grids:
        r = bench_grid(n, args)
        print(r, flush=True)
        rows.append(r)
    ref = rows[-1]
    lines = [
        "# 2D Couette cell (issue 4): structured Newton, exact block-tridiagonal LU",
        "",
        f"Device: {jax.devices()[0].device_kind} ({platform.processor() or platform.machine()},"
        f" {os.cpu_count()} CPUs), jax {jax.__version__}, float64."
        f" Scene: microgravity-cell, dimensions = 2{' , dry' if args.dry else ''}"
        f" {' '.join(args.set)}; grid nr x nz; default guess; median of {args.repeats}.",
        "",
        "| grid | M | compile s | solve s | Newton | ok | residual | Jacobian s | LU s |"
        " residual eval s | grad s | grad/solve | torque rel | power rel | mean sqrtT | dense solve s |",
        "|" + "---|" * 16,
    ]
    for r in rows:
        lines.append(
            f"| {r['grid']} | {r['M']} | {r['compile_s']:.1f} | {r['solve_s']:.3f} | {r['newton']} |"
            f" {r['ok']} | {r['residual']:.1e} | {r['jacobian_s']:.4f} | {r['factor_s']:.4f} |"
            f" {r['residual_s']:.5f} | {r['grad_s']:.4f} | {r['grad_s'] / r['solve_s']:.2f} |"
            f" {r.get('torque_rel', float('nan')):.1e} | {r.get('power_rel', float('nan')):.1e} |"
            f" {r.get('mean_sqrtT', float('nan')):.6f} | {r.get('dense_solve_s', float('nan')):.3f} |"
        )
    lines += ["", "GMRES iterations: 0 (direct block-tridiagonal factorisation, no Krylov).", ""]
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 4))
        for key, lab in (("mean_sqrtT", "mean sqrt(T)/dU"), ("torque_inner", "inner torque")):
            pts = [(r["solve_s"], abs(r[key] - ref[key]) / abs(ref[key])) for r in rows[:-1] if key in r]
            if pts:
                ax.loglog(*zip(*pts), "o-", label=lab)
                for (t, e), r in zip(pts, rows):
                    ax.annotate(r["grid"], (t, e), fontsize=7)
        ax.set_xlabel("solve time [s]")
        ax.set_ylabel(f"relative error vs {ref['grid']}")
        ax.set_title("2D cell: Newton work-precision")
        ax.legend()
        png = Path(args.out).with_suffix(".png")
        fig.tight_layout()
        fig.savefig(png, dpi=120)
        lines.append(f"Work-precision figure: `{png.name}`.")
    except Exception as exc:  # pragma: no cover
        lines.append(f"(figure skipped: {exc})")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
