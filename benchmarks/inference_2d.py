"""Benchmark: the inverse problems on the 2D (r, z) cell (issue 10 performance targets).

Measured in ONE run on one machine, after compilation (compile times reported apart):

1. **Jacobian vs solve** -- the depth-averaged sqrt(T)/dU profile's implicit Jacobian at the
   2D root (``inference.forward`` at a converged state: one Jacobian assembly, one exact
   factorisation, one tangent solve per parameter -- all the parameters that act in 2D, so
   more than the 3 of the target) against one cold 2D Newton-Krylov solve
   (``couette.solve_couette`` from its default guess). Target: Jacobian <= one solve.
2. **2D fit** -- Levenberg-Marquardt of ``rdiss_scale`` to a synthetic depth-averaged profile
   (2 % noise, truth 1.0) from a start 30 % off (1.3), each step warm-started from the
   previous root. Target: <= 8 iterations.
3. **warm sweep** -- profile and Jacobian (all parameters) at 16 Stokes numbers (2000 ... 30,
   log), each member a predictor-corrector continuation step from the previous ones
   (``forward.evaluate_batch`` of a 2D cell: tangent/Hermite predictor in 1/St, a chord
   corrector with the factorisation at the previous root), against 16 independent cold
   evaluations (``forward.evaluate`` without a start: 1D guess, 2D Newton-Krylov, Jacobian),
   both sides with the Jacobian of every parameter and again with that of the three P1 fit
   parameters only (``wrt``: what ``sensitivity`` computes for its ``--params``).
   Target: >= 3x faster. The range stops at St = 30 because at St = 20 the cold solve of this
   cell fails (its 1D guess does not converge and the Stokes continuation takes minutes), so
   both sides compare the same 16 converged members. The two sides alternate round by round
   (``--repeats`` rounds: one whole sweep, then the 16 cold evaluations), so a slow phase of
   the machine falls on both; each side's time is its best round (the sweep overlaps the
   members on the device, so only its whole time means something), and the ratio of each
   round is reported too, with the cold side's sum of per-member bests.

Default grid 64 x 16 (``--cells``, ``--cells-z``), scene ``microgravity-cell`` (P1 Fig. 2
cell, St = 50) with the Torquato g0 at nu_mean = 0.3 (converges from cold at every St of the
sweep). Writes ``benchmarks/results/inference_2d.md``.

    python benchmarks/inference_2d.py [--cells 64] [--cells-z 16] [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# One BLAS/LAPACK thread (before numpy/jaxlib load): on the loaded 2-core machine the
# factorisations' LAPACK threads made single timings of the Jacobian program 0.2 s or 4 s at
# random; both sides of every ratio run under the same setting (recorded in the results).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np


sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS_DIR, ensure_importable, machine_info, machine_markdown  # noqa: E402

ensure_importable()
import gasgrain  # noqa: E402

gasgrain.enable_float64()
import jax  # noqa: E402

from gasgrain.scenes import couette  # noqa: E402
from gasgrain.solver import RESULTS  # noqa: E402
from gasgrain.scenes.couette import model_from_scene, params_from_scene  # noqa: E402
from gasgrain.scenes.spec import load_scene  # noqa: E402
from inference import fit, forward, measured  # noqa: E402
from inference.parameters import set_values, stack_params  # noqa: E402


POINT = ["material.g0=torquato", "flow.nu_mean=0.3"]


def timed(f, repeats=3):
    out = f()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        jax.block_until_ready(jax.tree.leaves(out))
        ts.append(time.perf_counter() - t)
    return min(ts), out


#: the Jacobian columns of the P1 fits (R_diss, k1, restitution): the sweep's second setting
FIT3 = ("rdiss_scale", "k1", "e")


def sweep_vs_cold(model, members, wrt, repeats):
    """The warm sweep over ``members`` against their cold evaluations, both with the Jacobian
    of ``wrt`` (None: every parameter). The two sides alternate round by round (one whole
    sweep, then the cold evaluations), so a slow phase of the shared machine (timings here
    drift by up to 40 % within a minute) falls on both alike; each side's time is its best
    round, and the ratio of every round is kept."""
    n = len(members)
    batch = stack_params(members)
    sw = forward.evaluate_batch(model, batch, progress=False, wrt=wrt)  # compiles
    forward.evaluate(model, members[0], wrt=wrt)
    t_sweep, t_sweep_members = np.inf, np.full(n, np.inf)
    t_members, cold, rounds, t_cold = np.full(n, np.inf), [None] * n, [], np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        sw = forward.evaluate_batch(model, batch, progress=False, wrt=wrt)
        t_round = time.perf_counter() - t0
        t_sweep = min(t_sweep, t_round)
        t_sweep_members = np.minimum(t_sweep_members, forward.LAST_SWEEP_MEMBER_S)
        stats = list(forward.LAST_SWEEP)
        t0 = time.perf_counter()
        for k, p in enumerate(members):
            t1 = time.perf_counter()
            cold[k] = forward.evaluate(model, p, wrt=wrt)
            t_members[k] = min(t_members[k], time.perf_counter() - t1)
        t_cold_round = time.perf_counter() - t0
        t_cold = min(t_cold, t_cold_round)
        rounds.append(t_cold_round / t_round)
    dy = max(float(np.max(np.abs(c.y - sw.y[k]))) for k, c in enumerate(cold))
    djac = max(float(np.max(np.abs(a - b[k]))) for k, c in enumerate(cold)
               for a, b in zip(jax.tree.leaves(c.jac), jax.tree.leaves(sw.jac)))
    return dict(t_sweep=t_sweep, t_cold=t_cold, t_cold_members=float(t_members.sum()),
                rounds=rounds, sweep_members=t_sweep_members, cold_members=t_members,
                stats=stats, ok=bool(sw.ok.all()), ok_cold=all(bool(c.ok) for c in cold),
                dy=dy, djac=djac, cold=cold)


def sweep_lines(label, r, repeats):
    """Markdown lines on one setting of :func:`sweep_vs_cold`."""
    stats = r["stats"]
    return [
        f"**Sweep, Jacobian of {'every parameter' if label == 'all' else ', '.join(FIT3)}.** "
        f"Round ratios (whole cold evaluations / whole sweep): "
        f"{', '.join(f'{x:.2f}x' for x in r['rounds'])}; cold side as the sum of each "
        f"member's best round {r['t_cold_members']:.2f} s "
        f"({r['t_cold_members'] / r['t_sweep']:.2f}x).", "",
        "Per member, best of the rounds [ms] (the sweep's members overlap on the device): "
        f"sweep {np.round(1e3 * r['sweep_members']).astype(int).tolist()}, cold "
        f"{np.round(1e3 * r['cold_members']).astype(int).tolist()}.", "",
        f"All members converged: {r['ok']}; cold: {r['ok_cold']}; max |y_sweep - y_cold| = "
        f"{r['dy']:.1e}, max |jac_sweep - jac_cold| = {r['djac']:.1e}. Members after the "
        f"first (a cold evaluation): corrector iterations {[s_['steps'] for s_ in stats]}, "
        f"GMRES iterations {[s_['gmres'] for s_ in stats]}, refactorisations "
        f"{sum(s_['refreshes'] for s_ in stats)} in all, Hermite predictor "
        f"{sum(s_['hermite'] for s_ in stats)} of {len(stats)} (median time to the "
        f"corrector's convergence flag {np.median([s_['newton_s'] for s_ in stats]):.3f} s; "
        "the Jacobian at the root runs behind it on the device).", "",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--cells-z", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="16 x 6 grid, 4 sweep points")
    ap.add_argument("--out", type=Path, default=RESULTS_DIR / "inference_2d.md")
    args = ap.parse_args(argv)
    nr, nz, n_sweep = (16, 6, 4) if args.quick else (args.cells, args.cells_z, 16)
    sc = load_scene("microgravity-cell", [*POINT, f"geometry.cells={nr}",
                                          f"geometry.cells_z={nz}"])
    model, params = model_from_scene(sc), params_from_scene(sc)
    t_all = time.perf_counter()

    # 1. one cold solve vs the Jacobian at the root
    t0 = time.perf_counter()
    sol = couette.solve_couette(model, params)
    jax.block_until_ready(sol.Y)
    compile_solve = time.perf_counter() - t0
    t_solve, sol = timed(lambda: couette.solve_couette(model, params), args.repeats)
    assert bool(sol.result == RESULTS.successful), "cold 2D solve failed"
    t0 = time.perf_counter()
    ev = forward.evaluate(model, params, sol.Y, sol.z)
    compile_jac = time.perf_counter() - t0
    t_eval, ev = timed(lambda: forward.evaluate(model, params, sol.Y, sol.z), args.repeats)
    root = forward._root_fn(model, "sqrtT_over_dU", forward.COUETTE)
    t_jac, _ = timed(lambda: root(params, sol.Y, sol.z), args.repeats)
    n_par = sum(int(np.prod(np.shape(x)[1:]) or 1) for x in jax.tree.leaves(ev.jac))

    # 2. fit from 30 % off
    truth = set_values(params, ("rdiss_scale",), np.array([1.0]))
    data = measured.synthesize(model, truth, 0.02, seed=11)
    t0 = time.perf_counter()
    res = fit.fit_profile(model, params, data, ["rdiss_scale"], init={"rdiss_scale": 1.3})
    t_fit = time.perf_counter() - t0

    # 3. warm sweep vs cold evaluations over St (compiled by 1. and 2.; one untimed sweep),
    # with the Jacobian of every parameter and with that of the three P1 fits only
    St = np.geomspace(2000.0, 30.0, n_sweep)
    members = [set_values(params, ("stokes",), np.array([s])) for s in St]
    sweeps = {label: sweep_vs_cold(model, members, wrt, args.repeats)
              for label, wrt in (("all", None), ("fit3", FIT3))}
    full = sweeps["all"]
    root = forward._root_fn(model, "sqrtT_over_dU", forward.COUETTE)
    t_root, _ = timed(lambda: root(members[-1], full["cold"][-1].Y, full["cold"][-1].z),
                      args.repeats)
    t_cold_solve, _ = timed(lambda: couette.solve_couette(model, members[-1]), args.repeats)

    info = machine_info()
    rows = [
        ("Jacobian at the root (all %d parameters) / one cold 2D solve" % n_par,
         f"{t_jac:.3f} s / {t_solve:.3f} s", f"{t_jac / t_solve:.2f}", "<= 1",
         "yes" if t_jac <= t_solve else "no"),
        ("forward.evaluate at the root (Newton check + Jacobian) / solve",
         f"{t_eval:.3f} s / {t_solve:.3f} s", f"{t_eval / t_solve:.2f}", "(info)", ""),
        ("LM iterations, rdiss_scale from 1.3 (truth 1.0, 2 % noise)",
         f"{res.iterations} ({res.n_forward_solves} solves, {t_fit:.1f} s)",
         f"{res.values[0]:.4f} +- {res.stderr[0]:.4f}", "<= 8",
         "yes" if res.iterations <= 8 and res.converged else "no"),
        *[(f"{n_sweep} St (2000 ... 30) predictor-corrector sweep vs {n_sweep} cold "
           f"evaluations, Jacobian of {what}",
           f"{r['t_sweep']:.2f} s vs {r['t_cold']:.2f} s (best rounds)",
           f"{r['t_cold'] / r['t_sweep']:.2f}x (median round {np.median(r['rounds']):.2f}x)",
           ">= 3x", "yes" if r["t_cold"] >= 3 * r["t_sweep"] else "no")
          for what, r in ((f"all {n_par} parameters", sweeps["all"]),
                          ("rdiss_scale, k1, e (7 columns with St)", sweeps["fit3"]))],
    ]
    import subprocess

    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    text = "\n".join([
        "# Inverse problems on the 2D cell (issue 10)", "",
        *machine_markdown(info),
        "- threads: " + ", ".join(f"{v}={os.environ.get(v)}" for v in (
            "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")), "",
        f"`uptime` at the end: {uptime}. The machine is shared with other agents: absolute "
        "times are noise; each ratio compares two timings of the same run.", "",
        f"Scene `microgravity-cell` ({', '.join(POINT)}), {nr} x {nz} cells, float64. "
        f"Compile: cold solve {compile_solve:.0f} s, Jacobian at the root {compile_jac:.0f} s; "
        f"whole run {time.perf_counter() - t_all:.0f} s.", "",
        "| measurement | time | ratio / result | target | met |", "|---|---|---|---|---|",
        *[f"| {a} | {b} | {c} | {d} | {e} |" for a, b, c, d, e in rows], "",
        *[line for label, r in sweeps.items() for line in sweep_lines(label, r, args.repeats)],
        f"Jacobian program at the root alone (all parameters), best of {args.repeats}: "
        f"{t_root:.3f} s; one cold solve {t_cold_solve:.3f} s. Fit converged: "
        f"{res.converged} ({res.message}).", "",
    ])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not args.quick:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
