"""Benchmark: the frictional wall quadrature, the largest cost of a Couette residual.

The bumpy and flat frictional walls are Maxwellian collision averages by Gauss-Legendre
quadrature (:mod:`gasgrain.walls._collision`): ``2 x 24 x 32`` nodes per bumpy wall face and
32 per flat one, each a few ``erf``/``exp``/Bessel evaluations. In a 2D cell of 64 x 16 cells
that is 36 bumpy and 132 flat faces, and the quadrature was 2.8 of the 2.9 ms of one residual
evaluation. This script measures, in ONE run and interleaved, the two ways the node sums
can be reduced and the two ways the partial derivatives can share the node values:

- ``stacked`` (before): all rows (values, and tangents in derivatives) stacked into one
  elementwise reduction -- one kernel, but every row recomputes the whole node graph;
  partials with the values recomputed per direction (``_BATCH_VALUES = True``);
- ``per-row`` (now): each row reduced by its own product with the weights (a ``dot``), so
  the node values are materialised and computed once; the values shared between the
  directions of the partials (``_BATCH_VALUES = False``).

For each: the residual, its JVP (one direction) and the coloured Jacobian assembly of the 2D
cell (64 x 16), the implicit parameter Jacobian at its root (``inference.forward``), the
residual of the 1D cell (64 cells), the 2D Newton-Krylov solve from the 1D profile (a cold
2D solve without its 1D part), and the compile times. Writes ``benchmarks/results/wall_quadrature.md``.

    .venv/bin/python benchmarks/wall_quadrature.py [--cells 64] [--cells-z 16] [--quick] [--no-write]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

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

from gasgrain import solver as S  # noqa: E402
from gasgrain.scenes.couette import make_residual, model_from_scene, params_from_scene  # noqa: E402
from gasgrain.scenes.couette import solve as couette_solve  # noqa: E402
from gasgrain.scenes.spec import load_scene  # noqa: E402
from gasgrain.walls import _collision  # noqa: E402


POINT = ("material.g0=torquato", "flow.nu_mean=0.3")


class _variant:
    """Trace with the former (``stacked``) or the current (``per-row``) reduction; JAX's
    trace caches are cleared on entry and exit (the nested jits would reuse a trace)."""

    def __init__(self, stacked: bool):
        self.stacked = stacked

    def __enter__(self):
        self.saved = (_collision._STACKED_NODE_SUMS, _collision._BATCH_VALUES)
        jax.clear_caches()
        _collision._STACKED_NODE_SUMS = self.stacked
        _collision._BATCH_VALUES = self.stacked

    def __exit__(self, *exc):
        _collision._STACKED_NODE_SUMS, _collision._BATCH_VALUES = self.saved
        jax.clear_caches()


def programs(stacked, m2, p2, Y2, z2, m1, p1, Y1, z1, Yg, zg):
    from inference import forward

    fn2, fn1 = make_residual(m2), make_residual(m1)
    pattern = m2.jacobian_pattern()
    kw = dict(couette_solve._solver_kwargs(m2), ptc_dt0=couette_solve.PTC_DT0_WARM)
    with _variant(stacked):
        res = compile_aot(jax.jit(lambda Y, z, p: fn2(Y, z, p)), Y2, z2, p2)[0]
        jvp = compile_aot(jax.jit(lambda Y, z, p: jax.jvp(
            lambda a, b: fn2(a, b, p), (Y, z), (Y, z))[1]), Y2, z2, p2)[0]
        asm = compile_aot(jax.jit(lambda Y, z, p: S.structured_jacobian(fn2, Y, z, p, pattern)),
                          Y2, z2, p2)[0]
        res1 = compile_aot(jax.jit(lambda Y, z, p: fn1(Y, z, p)), Y1, z1, p1)[0]
        newton, t_newton = compile_aot(jax.jit(lambda p, Y, z: S.solve_structured(
            fn2, Y, z, p, **kw)), p2, Yg, zg)
        forward._root_fn.cache_clear()
        root_fn = forward._root_fn(m2, "sqrtT_over_dU", forward.COUETTE)
        root, t_root = compile_aot(root_fn, p2, Y2, z2)
        forward._root_fn.cache_clear()
    return dict(
        residual_2d=lambda: res(Y2, z2, p2), jvp_2d=lambda: jvp(Y2, z2, p2),
        assembly_2d=lambda: asm(Y2, z2, p2), root_jacobian_2d=lambda: root(p2, Y2, z2),
        residual_1d=lambda: res1(Y1, z1, p1), newton_2d=lambda: newton(p2, Yg, zg),
    ), dict(newton_2d=t_newton, root_jacobian_2d=t_root)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--cells-z", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--quick", action="store_true", help="16 x 6 cells, 3 repeats")
    a = ap.parse_args(argv)
    if a.quick:
        a.cells, a.cells_z, a.repeats = 16, 6, 3
    info = machine_info()
    t0 = time.perf_counter()
    sc2 = load_scene("microgravity-cell", [*POINT, f"geometry.cells={a.cells}",
                                           f"geometry.cells_z={a.cells_z}"])
    m2, p2 = model_from_scene(sc2), params_from_scene(sc2)
    sol = couette_solve.solve_couette(m2, p2)
    assert bool(sol.result == S.RESULTS.successful), "2D solve failed"
    Y2, z2 = sol.Y, sol.z
    sc1 = load_scene("microgravity-cell-1d", [*POINT, f"geometry.cells={a.cells}"])
    m1, p1 = model_from_scene(sc1), params_from_scene(sc1)
    s1 = couette_solve.solve_couette(m1, p1)
    Y1, z1 = s1.Y, s1.z
    r1 = couette_solve.solve_couette(m2.radial(), p2)
    Yg, zg = couette_solve._from_1d(m2, p2, r1.Y, r1.z)
    progress("compiling the per-row variant")
    new, c_new = programs(False, m2, p2, Y2, z2, m1, p1, Y1, z1, Yg, zg)
    progress("compiling the stacked variant")
    old, c_old = programs(True, m2, p2, Y2, z2, m1, p1, Y1, z1, Yg, zg)
    fns = {**{f"new {k}": f for k, f in new.items()}, **{f"old {k}": f for k, f in old.items()}}
    t = best_of_interleaved(fns, k=a.repeats, budget_s=120.0)
    # the same numbers either way
    diffs = {}
    for k in new:
        x = jax.tree.leaves(t[f"new {k}"].out)
        y = jax.tree.leaves(t[f"old {k}"].out)
        pairs = [(jnp.asarray(u, float), jnp.asarray(v, float)) for u, v in zip(x, y)
                 if jnp.issubdtype(jnp.asarray(u).dtype, jnp.inexact) and jnp.size(u)]
        diffs[k] = (max(float(jnp.max(jnp.abs(u - v))) for u, v in pairs),
                    max(float(jnp.max(jnp.abs(v))) for _, v in pairs))
    labels = dict(residual_2d="2D residual", jvp_2d="2D residual JVP (one direction)",
                  assembly_2d="2D coloured Jacobian assembly",
                  root_jacobian_2d="2D parameter Jacobian at the root (all parameters)",
                  residual_1d="1D residual",
                  newton_2d="2D Newton-Krylov solve from the 1D guess")
    rows = []
    for k, lab in labels.items():
        o, n_ = t[f"old {k}"].best, t[f"new {k}"].best
        rows.append([lab, f"{1e3 * o:.3f}", f"{1e3 * n_:.3f}", f"{o / n_:.2f}",
                     f"{diffs[k][0]:.1e} / {diffs[k][1]:.1e}"])
    crow = [[k, f"{c_old[k]:.1f}", f"{c_new[k]:.1f}", f"{c_new[k] / c_old[k]:.2f}"]
            for k in c_old]
    lines = [
        "# Frictional wall quadrature: stacked vs per-row node sums", "",
        "Generated by `benchmarks/wall_quadrature.py`; all numbers from one run, interleaved "
        f"(best of {a.repeats}), {time.perf_counter() - t0:.0f} s in all.", "",
        *machine_markdown(info),
        f"- load average at the end: {tuple(round(x, 2) for x in os.getloadavg())}",
        f"- 2D cell `microgravity-cell` {a.cells} x {a.cells_z} and 1D cell "
        f"`microgravity-cell-1d` {a.cells} cells, `{' '.join(POINT)}`, float64, at the root", "",
        *markdown_table(["program", "stacked [ms]", "per-row [ms]", "speed-up",
                         "max abs difference / max abs value"], rows), "",
        "Compile time [s] (ahead of time, this process; JAX's persistent cache off):", "",
        *markdown_table(["program", "stacked", "per-row", "ratio"], crow), "",
        "`stacked`: the node sums of every row in one elementwise reduction and the partials "
        "with the values recomputed per direction (the code before this change); "
        "`per-row`: one weighted `dot` per row and the values shared (the code now). The "
        "values agree to round-off (last column; the residuals are evaluated at the root, "
        "where they are themselves round-off).", "",
    ]
    report(lines, "wall_quadrature.md", write=not a.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
