"""Benchmark: what accuracy costs in 2D (issue 14, item 5) -- grid and precision vs time.

The 2D (r, z) cell ``microgravity-cell`` (P1 Fig. 2 conditions: St = 50, nu_mean = 0.40,
Torquato g0) on ``N x N`` grids (``geometry.cells = geometry.cells_z = N``), solved as
``gasgrain solve`` solves it (``couette.solve_couette``: the 1D radial profile first, then
Newton-Krylov in 2D), in float64 and float32. For each grid and precision it records

- **compile** time: the first solve of the model structure minus the best later solve
  (tracing + XLA compilation of the 1D and 2D solvers; paid once per structure, then served
  by the persistent compilation cache, which this script leaves off);
- **solve** time: best of ``--repeats`` calls of the compiled solve;
- the discretisation error of three observables against a grid-converged reference:

  * the depth-averaged sqrt(T)/dU profile (the quantity of P1 Fig. 2): max over common
    radial points (linear interpolation of the cell centres) of |y - y*|, relative to max y*;
  * the inner-wall torque ``M_inner`` (per radian and unit depth; ``couette.balances``),
    relative;
  * a **fitted** ``rdiss_scale``: the reference profile (R_diss at its value 1) is taken as
    noise-free data (sigma = 2 % of y at the common points) and ``rdiss_scale`` is fitted on
    each grid with ``inference.fit.fit_profile`` (Levenberg-Marquardt, warm-started at the
    truth); |fit - 1| is the discretisation bias of such a fit on that grid.

Reference: Richardson extrapolation from three float64 grids (default 32^2, 64^2, 128^2,
refinement ratio 2): observed order ``p = log(|Q1 - Q2| / |Q2 - Q3|) / log 2`` per observable
(the profile: from the max-norm differences), clipped to [1, 3], and
``Q* = Q3 + (Q3 - Q2) / (2^p - 1)`` (Roache 1998, *Verification and Validation in
Computational Science and Engineering*, §5.4; Richardson 1911). The finest grid's error is
then the Richardson error estimate itself (not an independent measurement). The same order
from the coarser triple (16, 32, 64) is reported as a check that the grids are in the
asymptotic range.

float32: the package's float32 path is a model built from a scene with ``numerics.precision
= "float32"`` (``solve_scene`` refuses it), run in a subprocess with JAX's x64 switched off
(``--_f32-worker``). The float32 residual cannot certify convergence at these grids (its
round-off floor, ~3 eps32 N^2 of the scaled max norm, is 1e-4 at 16^2 and 6e-3 at 128^2), so
each float32 solve makes the float64 solve's Newton runs with their step counts (the 1D runs
of the guess, then 2D) -- the same work, in the other precision. The float32 fit uses a model whose tolerance is 10 eps32 N^2
(three times that floor), so its warm solves can converge.

    python benchmarks/couette_2d_work_precision.py [--quick] [--grids 16 24 32 48 64 96 128]

``--quick``: grids 16, 24, 32 (Richardson from them: a check that the script runs, not a
result). Writes ``benchmarks/results/couette_2d_work_precision.{md,png,json}`` (not with
``--quick`` or ``--no-write``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np


sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    RESULTS_DIR, best_of, ensure_importable, fmt, machine_info, machine_markdown,
    markdown_table, progress, write_text_atomic,
)


ensure_importable()
F32_WORKER = "--_f32-worker" in sys.argv
import gasgrain  # noqa: E402

if not F32_WORKER:
    gasgrain.enable_float64()  # import gasgrain changes no JAX setting
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from gasgrain.scenes import couette  # noqa: E402
from gasgrain.scenes.couette import solve as couette_solve  # noqa: E402  (private helpers)
from gasgrain.scenes.couette import model_from_scene, params_from_scene  # noqa: E402
from gasgrain.scenes.spec import load_scene  # noqa: E402

import inference  # noqa: E402,F401  (switches float64 on: the float32 worker turns it off below)
from inference import fit as _fit  # noqa: E402
from inference.measured import MeasuredProfile  # noqa: E402

if F32_WORKER:
    jax.config.update("jax_enable_x64", False)
    warnings.filterwarnings("ignore", message=".*Explicitly requested dtype.*")


SCENE = "microgravity-cell"
POINT: tuple[str, ...] = ()  # the built-in Fig. 2 cell as shipped (St 50, nu_mean 0.40)
GRIDS = [16, 24, 32, 48, 64, 96, 128]
QUICK_GRIDS = [16, 24, 32]
N_COMMON = 65  # common radial points of the profile error and of the fit's data
FIT_SIGMA = 0.02  # relative sigma of the noise-free fit data (only weights the points)
EPS32 = float(np.finfo(np.float32).eps)


# ----------------------------------------------------------------------------- building blocks
def build(n, overrides=()):
    ov = ["geometry.dimensions=2", f"geometry.cells={n}", f"geometry.cells_z={n}", *POINT,
          *overrides]
    sc = load_scene(SCENE, ov)
    return model_from_scene(sc), params_from_scene(sc)


def observables(model, params, sol):
    """Depth-averaged profile (r, sqrtT/dU) and the inner-wall torque, as float64 numpy."""
    prof = couette.profile(model, params, sol.Y, sol.z)
    b = couette.balances(sol.Y, sol.z, params, model)
    return dict(r=np.asarray(prof["r_over_d"], np.float64).tolist(),
                sqrtT=np.asarray(prof["sqrtT_over_dU"], np.float64).tolist(),
                torque=float(b["torque_inner"]),
                torque_imbalance=float(b["torque_imbalance_rel"]))


def guess_runs(model, params):
    """The 1D Newton runs of the 2D default guess, as ``solve_couette`` makes them on the
    radial cell: ``[(ptc_dt0, steps), ...]`` (a bold pseudo time step first, the cautious
    one if that failed; the last run gives the guess)."""
    _, run1, guess1 = couette_solve._compiled(model.radial())
    Y0, z0 = guess1(params)
    runs = []
    for dt in (couette_solve.PTC_DT0_FAST, couette_solve.PTC_DT0):
        s = run1(params, Y0, z0, jnp.asarray(dt))
        runs.append((dt, int(s.steps)))
        if couette_solve._ok(s):
            break
    return runs


def finite(sol) -> bool:
    return bool(np.all(np.isfinite(np.asarray(sol.Y))))


# ----------------------------------------------------------------------------- float64 solves
def measure64(grids, repeats, budget):
    """Rows of compile s, solve s, Newton steps, profile and torque for each grid (float64),
    and the converged states (for the fits)."""
    rows, states = [], {}
    for n in grids:
        model, params = build(n)
        t0 = time.perf_counter()
        sol, info = couette.solve_couette_with_guess(model, params)
        jax.block_until_ready(sol.Y)
        first = time.perf_counter() - t0
        t = best_of(lambda: couette.solve_couette(model, params), repeats, budget)
        sol = t.out
        runs_1d = guess_runs(model, params)
        ok = couette_solve._ok(sol)
        row = dict(n=n, dtype=str(sol.Y.dtype), compile=max(first - t.best, 0.0),
                   first=first, solve=t.best, reps=t.reps, newton=int(sol.steps),
                   newton_1d=runs_1d[-1][1], runs_1d=runs_1d, guess=info.get("guess"),
                   warm_start_failed=bool(info.get("warm_start_failed", False)),
                   gmres=int(sol.linear_iterations), refreshes=int(sol.jacobian_refreshes),
                   ok=ok, finite=finite(sol), fnorm=float(sol.residual_norm),
                   **observables(model, params, sol))
        rows.append(row)
        states[n] = (model, params, sol.Y, sol.z)
        progress(f"float64 {n:4d}^2: compile {row['compile']:6.1f} s, solve {t.best:7.3f} s "
                 f"({t.reps} reps), Newton {row['newton']} (+1D {runs_1d}), GMRES "
                 f"{row['gmres']}, {'ok' if ok else 'NOT converged'}, torque "
                 f"{row['torque']:.8g}")
    return rows, states


# ----------------------------------------------------------------------------- fits
def fit_data(ref):
    """The reference profile as noise-free data (sigma = FIT_SIGMA * y)."""
    y = np.asarray(ref["profile"], np.float64)
    return MeasuredProfile(np.asarray(ref["common"], np.float64), y, FIT_SIGMA * y,
                           ["reference profile (Richardson), rdiss_scale = 1, no noise"])


def fit_row(n, model, params, Y, z, data, dtype):
    """Fit rdiss_scale on one grid (warm-started from the converged state at the truth).

    The first call compiles the implicit Jacobian at the root (``fit compile``); the fit is
    then timed on its own."""
    t0 = time.perf_counter()
    _fit.forward.evaluate(model, params, Y, z)  # compiles the root Jacobian (and warm solve)
    comp = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = _fit.fit_profile(model, params, data, ["rdiss_scale"], init={"rdiss_scale": 1.0},
                           state=(Y, z))
    t_fit = time.perf_counter() - t0
    row = dict(n=n, dtype=dtype, fit_compile=comp, fit_time=t_fit,
               rdiss=float(res.values[0]), rdiss_stderr=float(res.stderr[0]),
               fit_iterations=int(res.iterations), fit_solves=int(res.n_forward_solves),
               fit_converged=bool(res.converged), fit_chi2_per_dof=float(res.chi2_per_dof),
               fit_message=res.message)
    progress(f"fit {dtype} {n:4d}^2: rdiss_scale {row['rdiss']:.6f} (bias "
             f"{row['rdiss'] - 1:+.2e}), {row['fit_iterations']} it, {row['fit_solves']} solves,"
             f" {t_fit:.1f} s (+{comp:.1f} s compile), chi2/dof {row['fit_chi2_per_dof']:.3g}, "
             f"{res.message}")
    return row


def safe_fit(*args):
    try:
        return fit_row(*args)
    except Exception as exc:  # a fit that cannot run is a result, not a crash of the run
        progress(f"fit {args[-1]} {args[0]}^2 failed: {type(exc).__name__}: {exc}")
        return dict(n=args[0], dtype=args[-1], fit_error=f"{type(exc).__name__}: {exc}")


# ----------------------------------------------------------------------------- float32 worker
def _fixed_steps_solver(model, params, runs_1d, steps_2d):
    """The path of ``solve_couette`` (1D profile -> extended in z -> warm 2D Newton-Krylov)
    with the float64 solve's 1D runs ``[(ptc_dt0, steps), ...]`` and its 2D step count, each
    run with that fixed number of Newton steps: ``solve() -> (sol1, sol2)``."""
    twod = dataclasses.replace(model, max_steps=int(steps_2d))
    _, run2, _ = couette_solve._compiled(twod)
    runs = []
    for dt, steps in runs_1d:
        _, run1, guess1 = couette_solve._compiled(
            dataclasses.replace(model.radial(), max_steps=int(steps)))
        runs.append((run1, jnp.asarray(dt, jnp.float32)))
    Y0, z0 = guess1(params)
    dt2 = jnp.asarray(couette_solve.PTC_DT0_WARM, jnp.float32)

    def solve():
        for run1, dt1 in runs:
            s1 = run1(params, Y0, z0, dt1)
        Y1, z1 = couette_solve._from_1d(twod, params, s1.Y, s1.z)
        s2 = run2(params, Y1, z1, dt2)
        jax.block_until_ready(s2.Y)
        return s1, s2

    return twod, solve


def f32_worker(spec_path, out_path):
    """Subprocess entry (x64 off): float32 solves with the float64 step counts, and fits."""
    spec = json.loads(Path(spec_path).read_text())
    data = MeasuredProfile(*(np.asarray(spec["data"][k]) for k in ("r", "y", "sigma")))
    rows, fits = [], []
    for n in spec["grids"]:
        model, params = build(n, ["numerics.precision=float32", "numerics.tol=1e-4"])
        s1d, s2d = spec["steps"][str(n)]
        twod, solve = _fixed_steps_solver(model, params, s1d, s2d)
        t0 = time.perf_counter()
        solve()
        first = time.perf_counter() - t0
        t = best_of(solve, spec["repeats"], spec["budget"])
        s1, sol = t.out
        if sol.Y.dtype != jnp.float32:
            raise RuntimeError(f"float32 worker produced {sol.Y.dtype}")
        row = dict(n=n, dtype=str(sol.Y.dtype), compile=max(first - t.best, 0.0), first=first,
                   solve=t.best, reps=t.reps, newton=int(sol.steps), newton_1d=int(s1.steps),
                   runs_1d=s1d, fnorm_1d=float(s1.residual_norm),
                   gmres=int(sol.linear_iterations), refreshes=int(sol.jacobian_refreshes),
                   ok=couette_solve._ok(sol), finite=finite(sol),
                   fnorm=float(sol.residual_norm), **observables(twod, params, sol))
        rows.append(row)
        progress(f"float32 {n:4d}^2: compile {row['compile']:6.1f} s, solve {t.best:7.3f} s, "
                 f"Newton {row['newton']} (+{row['newton_1d']} 1D), GMRES {row['gmres']}, "
                 f"|F| {row['fnorm']:.1e}, torque {row['torque']:.8g}")
        if n in spec["fit_grids"]:
            tol = 10.0 * EPS32 * n**2
            fm, fp = build(n, ["numerics.precision=float32", f"numerics.tol={tol:.3g}"])
            fits.append(dict(safe_fit(n, fm, fp, sol.Y, sol.z, data, "float32"), fit_tol=tol))
        Path(out_path).write_text(json.dumps(dict(rows=rows, fits=fits)))  # partial results
    Path(out_path).write_text(json.dumps(dict(rows=rows, fits=fits)))


def run_f32(grids, steps, fit_grids, data, repeats, budget):
    with tempfile.TemporaryDirectory() as tmp:
        spec, out = Path(tmp) / "spec.json", Path(tmp) / "out.json"
        spec.write_text(json.dumps(dict(
            grids=grids, steps={str(k): v for k, v in steps.items()}, fit_grids=fit_grids,
            repeats=repeats, budget=budget,
            data=dict(r=data.r_over_d.tolist(), y=data.sqrtT_over_dU.tolist(),
                      sigma=data.sigma.tolist()))))
        rc = subprocess.call([sys.executable, str(Path(__file__).resolve()), "--_f32-worker",
                              str(spec), str(out)], env=dict(os.environ))
        res = json.loads(out.read_text()) if out.exists() else dict(rows=[], fits=[])
        if rc != 0:
            progress(f"float32 worker failed (exit {rc}); keeping its {len(res['rows'])} rows")
        return res, rc


# ----------------------------------------------------------------------------- reference
def order(d_coarse, d_fine, ratio):
    """Observed order from two successive differences (refinement ``ratio``), in [1, 3]."""
    if not (d_coarse > 0 and d_fine > 0):
        return float("nan")
    return math.log(d_coarse / d_fine) / math.log(ratio)


def clip_order(p):
    return 2.0 if not math.isfinite(p) else min(max(p, 1.0), 3.0)


def richardson_triple(rows, common):
    """Profiles at the common points, torques and orders of three grids (coarse -> fine)."""
    ns = [r["n"] for r in rows]
    ratio = ns[1] / ns[0]
    if abs(ns[2] / ns[1] - ratio) > 1e-9:
        raise ValueError(f"Richardson grids {ns} are not refined by a constant ratio")
    P = [np.interp(common, r["r"], r["sqrtT"]) for r in rows]
    Q = [r["torque"] for r in rows]
    p_prof = order(np.max(np.abs(P[0] - P[1])), np.max(np.abs(P[1] - P[2])), ratio)
    p_torque = order(abs(Q[0] - Q[1]), abs(Q[1] - Q[2]), ratio)
    return dict(grids=ns, ratio=ratio, P=P, Q=Q, p_profile=p_prof, p_torque=p_torque)


def reference(rows64, rich_grids, check_grids):
    by_n = {r["n"]: r for r in rows64}
    common = np.linspace(max(r["r"][0] for r in rows64), min(r["r"][-1] for r in rows64),
                         N_COMMON)
    tr = richardson_triple([by_n[n] for n in rich_grids], common)
    pp, pt, k = clip_order(tr["p_profile"]), clip_order(tr["p_torque"]), tr["ratio"]
    prof = tr["P"][2] + (tr["P"][2] - tr["P"][1]) / (k**pp - 1.0)
    torque = tr["Q"][2] + (tr["Q"][2] - tr["Q"][1]) / (k**pt - 1.0)
    check = None
    if check_grids and all(n in by_n for n in check_grids):
        c = richardson_triple([by_n[n] for n in check_grids], common)
        check = dict(grids=c["grids"], p_profile=c["p_profile"], p_torque=c["p_torque"])
    return dict(common=common, profile=prof, torque=torque, grids=tr["grids"],
                p_profile=tr["p_profile"], p_torque=tr["p_torque"], p_profile_used=pp,
                p_torque_used=pt, check=check)


def add_errors(rows, ref):
    scale = float(np.max(np.abs(ref["profile"])))
    for row in rows:
        prof = np.interp(ref["common"], row["r"], row["sqrtT"])
        row["err_profile"] = float(np.max(np.abs(prof - ref["profile"]))) / scale
        row["err_torque"] = abs(row["torque"] - ref["torque"]) / abs(ref["torque"])


# ----------------------------------------------------------------------------- report
def report(res) -> str:
    ref, info = res["ref"], res["info"]
    fits = {(f["dtype"], f["n"]): f for f in res["fits64"] + res["fits32"]}
    lines = ["# 2D work–precision: grid and precision against time (issue 14, item 5)", "",
             f"Generated by `benchmarks/couette_2d_work_precision.py"
             f"{' ' + ' '.join(res['argv']) if res['argv'] else ''}`; all numbers from one run "
             f"({res['wall_s'] / 60:.1f} min, compiles included).", ""]
    lines += machine_markdown(info)
    lines += [f"- load average (1, 5, 15 min) at the end: {res['load_end']}; `uptime`: "
              f"{res['uptime']}",
              "- the machine is shared with other jobs (2 cores, several agents): absolute "
              "seconds are noise; compare rows of this table with each other",
              f"- scene `{SCENE}` (P1 Fig. 2 cell: St = 50, nu_mean = 0.40, Torquato g0, gas "
              "dissipation, curvature, bump friction), `geometry.dimensions = 2`, "
              "`cells = cells_z = N`; float64 at `numerics.tol = 1e-10` (the default)", ""]
    chk = ref["check"]
    lines += [
        "## Reference", "",
        f"Richardson extrapolation from {', '.join(f'{n}²' for n in ref['grids'])} (float64, "
        f"ratio 2): observed order of the profile p = {ref['p_profile']:.2f}, of the torque "
        f"p = {ref['p_torque']:.2f} (used: {ref['p_profile_used']:.2f}, "
        f"{ref['p_torque_used']:.2f}); M_inner* = {ref['torque']:.10g}."
        + (f" Check from {', '.join(f'{n}²' for n in chk['grids'])}: p = "
           f"{chk['p_profile']:.2f} (profile), {chk['p_torque']:.2f} (torque)." if chk else ""),
        "", f"Fit data: the reference profile at {N_COMMON} radial points (r/d "
        f"{ref['common'][0]:.3f} ... {ref['common'][-1]:.3f}), no noise, sigma = "
        f"{FIT_SIGMA:g} y; truth rdiss_scale = 1.", "",
        "## Table", ""]
    table = []
    for r in res["rows64"] + res["rows32"]:
        f = fits.get((r["dtype"], r["n"]), {})
        fit_err = abs(f["rdiss"] - 1.0) if "rdiss" in f else None
        table.append((
            f"{r['n']}²", r["dtype"], fmt(r["compile"], ".1f"), fmt(r.get("compile_aot"), ".1f"),
            fmt(r["solve"], ".3f"),
            f"{r['newton']} + " + "/".join(str(k) for _, k in r["runs_1d"]), r["gmres"], fmt(r["fnorm"], ".1e"),
            fmt(r["err_profile"], ".2e"), fmt(r["err_torque"], ".2e"),
            fmt(f.get("rdiss"), ".6f"), fmt(fit_err, ".2e"),
            fmt(f.get("fit_time"), ".1f") + (f" ({f['fit_iterations']} it)" if f.get(
                "fit_iterations") is not None else ""), fmt(f.get("fit_compile"), ".1f")))
    lines += markdown_table(
        ["grid", "dtype", "compile s", "compile AOT s", "solve s", "Newton 2D + 1D", "GMRES",
         "final |F|", "err profile", "err torque", "fitted rdiss_scale", "fit bias", "fit s",
         "fit compile s"], table, "ll" + "r" * 12)
    bad = [f for f in res["fits64"] + res["fits32"] if "fit_error" in f]
    if bad:
        lines += ["", "Fits that did not run: " + "; ".join(
            f"{f['dtype']} {f['n']}²: {f['fit_error']}" for f in bad)]
    if res.get("f32_rc"):
        lines += ["", f"The float32 worker exited with {res['f32_rc']} (see the log); its "
                  "finished rows are shown."]
    lines += [
        "", "Columns: *compile* = first solve of the structure minus the best solve (tracing "
        "and XLA compilation of the 1D-guess and 2D solvers, cold: no persistent cache; under "
        "load this difference is noisy); *compile AOT* = the same executables compiled ahead "
        "of time (`couette.solve._precompile`: `lower().compile()` of the 2D and 1D solvers, "
        "the guesses and the 1D-to-2D extension) in a separate process after the run "
        "(`--aot-compile`; float64 only); "
        "*solve* = best of the timed solves (1D guess included); *Newton 2D + 1D* = Newton "
        "steps of the 2D solve + of the 1D runs of its guess (`solve_couette` tries a bold "
        "pseudo time step first, PTC_DT0_FAST = 1, and, if that fails, the cautious PTC_DT0 = "
        "0.1: `60/21` = a failed bold run of 60 steps, then 21 steps); *GMRES* = GMRES iterations of the 2D "
        "solve; *err profile* = max over the common points of |y - y*| / max y* (depth-"
        "averaged sqrt(T)/dU); *err torque* = |M - M*| / |M*| (inner bumpy wall); "
        "*fit bias* = |fitted rdiss_scale - 1|; *fit s* = wall time of the fit after its "
        "compile (warm-started at the truth); *fit compile s* = first evaluation of the "
        "implicit Jacobian at the root (compilation).", "",
        "Figure: `couette_2d_work_precision.png`.", "",
        "## Notes", "", *res.get("notes", []), *NOTES, ""]
    return "\n".join(lines)


NOTES = [
    "- The finest float64 grid's errors are Richardson error estimates (|Q_h - Q*| = "
    "|Q_h - Q_2h| / (2^p - 1)), not independent measurements; the coarser grids' errors are "
    "measured against Q*.",
    "- float32: x64 off in a subprocess, the model from `numerics.precision = \"float32\"`, "
    "the same 1D-guess + 2D Newton-Krylov path with the float64 solve's step counts (the "
    "float32 residual's round-off floor, ~3 eps32 N^2, lies above any tolerance that would "
    "certify convergence: 1e-4 at 16², 6e-3 at 128²). Its float32 fit uses a model with "
    "`numerics.tol = 10 eps32 N^2`. Compile times in float32 are for the same programs in the "
    "other dtype.",
    "- The fit starts at the truth (rdiss_scale = 1) from the converged state there, so *fit "
    "s* is the cost of a fit that is already close; a fit from far costs more iterations of "
    "the same kind (`benchmarks/results/inference_2d.md`).",
    "- Compile time is a cost per model structure (grid size, effects, closures, dtype): a "
    "second run with the persistent compilation cache on (the command line's default) loads "
    "these programs instead (`benchmarks/results/compile_cli.md`).",
]


def figure(res, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    (a_prof, a_torque), (a_fit, a_bar) = axes
    fits = {(f["dtype"], f["n"]): f for f in res["fits64"] + res["fits32"] if "rdiss" in f}
    series = (("float64", res["rows64"], "o-", "C0"), ("float32", res["rows32"], "s--", "C3"))
    for label, rows, style, col in series:
        if not rows:
            continue
        for ax, key in ((a_prof, "err_profile"), (a_torque, "err_torque")):
            pts = [(r["solve"], max(r[key], 1e-16), r["n"]) for r in rows]
            t, e, nn = zip(*pts)
            ax.loglog(t, e, style, color=col, label=f"{label}: solve")
            for ti, ei, ni in pts:
                ax.annotate(f"{ni}²", (ti, ei), textcoords="offset points", xytext=(4, 4),
                            fontsize=7)
            ax.loglog([r.get("compile_aot", r["compile"]) + r["solve"] for r in rows], e,
                      style[0] + ":",
                      color=col, mfc="none", alpha=0.6,
                      label=f"{label}: first run (compile + solve)")
        pts = [(fits[(label, r["n"])]["fit_time"], max(abs(fits[(label, r["n"])]["rdiss"] - 1),
                                                     1e-16), r["n"])
               for r in rows if (label, r["n"]) in fits]
        if pts:
            t, e, nn = zip(*pts)
            a_fit.loglog(t, e, style, color=col, label=label)
            for ti, ei, ni in pts:
                a_fit.annotate(f"{ni}²", (ti, ei), textcoords="offset points", xytext=(4, 4),
                               fontsize=7)
    a_prof.set(xlabel="solve time [s]", ylabel="max |Δ y| / max y*  (y = depth-avg √T/ΔU)",
               title="depth-averaged profile: error vs solve time")
    a_torque.set(xlabel="solve time [s]", ylabel="|M − M*| / |M*|",
                 title="inner-wall torque: error vs solve time")
    a_fit.set(xlabel="fit time [s] (after compile)", ylabel="|fitted rdiss_scale − 1|",
              title="fitted rdiss_scale: discretisation bias vs fit time")
    grids = sorted({r["n"] for r in res["rows64"] + res["rows32"]})
    x = np.arange(len(grids))
    w = 0.2
    for k, (label, rows, _, col) in enumerate(series):
        by = {r["n"]: r for r in rows}
        comp = [by[n].get("compile_aot", by[n]["compile"]) if n in by else np.nan
                for n in grids]
        solve = [by[n]["solve"] if n in by else np.nan for n in grids]
        off = -1.5 * w if k == 0 else 0.5 * w
        a_bar.bar(x + off, comp, w, color=col, alpha=0.45, hatch="//",
                  label=f"compile {label}")
        a_bar.bar(x + off + w, solve, w, color=col, label=f"solve {label}")
    a_bar.set_yscale("log")
    a_bar.set_xticks(x, [f"{n}²" for n in grids])
    a_bar.set(ylabel="seconds", xlabel="grid N × N",
              title="compile (once per structure; cached after) beside solve")
    for ax in axes.ravel():
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"2D Couette cell ({SCENE}), reference: Richardson from "
                 f"{', '.join(f'{n}²' for n in res['ref']['grids'])}; "
                 f"{res['info']['cpu']}, load {res['info']['load_avg']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="grids 16 24 32; writes nothing")
    ap.add_argument("--grids", type=int, nargs="+", default=None)
    ap.add_argument("--richardson", type=int, nargs=3, default=None,
                    help="three grids refined by a constant ratio (default 32 64 128)")
    ap.add_argument("--f32-grids", type=int, nargs="*", default=None)
    ap.add_argument("--fit-grids", type=int, nargs="*", default=None)
    ap.add_argument("--f32-fit-grids", type=int, nargs="*", default=None)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--budget", type=float, default=30.0)
    ap.add_argument("--no-float32", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--out-dir", type=Path, default=RESULTS_DIR)
    ap.add_argument("--from-json", type=Path, default=None,
                    help="rewrite the .md and .png from a results .json (no solves)")
    ap.add_argument("--aot-compile", type=Path, default=None, metavar="JSON",
                    help="time the ahead-of-time compile of each float64 grid of a results "
                    ".json in this (fresh) process, add it, rewrite .md/.png/.json")
    ap.add_argument("--retime-max", type=int, default=48,
                    help="with --aot-compile: retime the solves of grids up to this size")
    ap.add_argument("--aot-grids", type=int, nargs="*", default=None,
                    help="with --aot-compile: only these grids")
    ap.add_argument("--_f32-worker", nargs=2, help=argparse.SUPPRESS)
    raw = list(sys.argv[1:] if argv is None else argv)
    a = ap.parse_args(raw)
    if a._f32_worker:
        return f32_worker(*a._f32_worker)
    if a.aot_compile:
        return aot_compile(a.aot_compile, a.out_dir, retime_max=a.retime_max,
                           grids=a.aot_grids)
    if a.from_json:
        res = json.loads(a.from_json.read_text())
        res["ref"] = {k: (np.asarray(v) if k in ("common", "profile") else v)
                      for k, v in res["ref"].items()}
        write_text_atomic(a.out_dir / "couette_2d_work_precision.md", report(res))
        figure(res, a.out_dir / "couette_2d_work_precision.png")
        return res
    t_start = time.perf_counter()
    grids = sorted(set(a.grids or (QUICK_GRIDS if a.quick else GRIDS)))
    rich = a.richardson
    if rich is None:
        pow2 = [n for n in (16, 32, 64, 128, 256) if n in grids]
        rich = pow2[-3:] if len(pow2) >= 3 else grids[-3:]
    check = None
    if len(rich) == 3 and rich[1] == 2 * rich[0]:
        c = [rich[0] // 2, rich[0], rich[1]]
        check = c if all(n in grids for n in c) else None
    if any(n not in grids for n in rich):
        ap.error(f"--richardson grids {rich} must be among --grids {grids}")
    info = machine_info()
    progress(f"grids {grids}, Richardson {rich}, load {info['load_avg']}")
    rows64, states = measure64(grids, a.repeats, a.budget)
    if a.quick and a.richardson is None:
        # three grids without a constant ratio: extrapolate from the two finest with p = 2
        by_n = {r["n"]: r for r in rows64}
        ref = _two_grid_reference(rows64, by_n[grids[-2]], by_n[grids[-1]])
    else:
        ref = reference(rows64, rich, check)
    add_errors(rows64, ref)
    data = fit_data(ref)
    fit_grids = grids if a.fit_grids is None else a.fit_grids
    fits64 = [safe_fit(n, *states[n], data, "float64") for n in grids if n in fit_grids]
    writing = not (a.no_write or a.quick)

    def finish(rows32, fits32, rc32, partial=False):
        uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        res = dict(info=info, argv=raw, rows64=rows64, rows32=rows32, fits64=fits64,
                   fits32=fits32, f32_rc=rc32, ref=ref, wall_s=time.perf_counter() - t_start,
                   load_end=tuple(round(x, 2) for x in os.getloadavg()), uptime=uptime,
                   notes=["- PARTIAL: float64 only, the float32 part is still running."]
                   if partial else [])
        text = report(res)
        if not partial:
            print(text)
        if writing:
            write_text_atomic(a.out_dir / "couette_2d_work_precision.md", text)
            figure(res, a.out_dir / "couette_2d_work_precision.png")
            js = dict(res, ref={k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                for k, v in ref.items()})
            write_text_atomic(a.out_dir / "couette_2d_work_precision.json",
                              json.dumps(js, indent=1, default=float))
            progress(f"wrote {a.out_dir / 'couette_2d_work_precision'}.{{md,png,json}}"
                     + (" (partial)" if partial else ""))
        elif a.quick:
            figure(res, Path(tempfile.gettempdir()) / "couette_2d_work_precision_quick.png")
        return res

    rows32, fits32, rc32 = [], [], 0
    if not a.no_float32:
        finish([], [], 0, partial=True)  # the float64 results are safe if the rest fails
        f32_grids = grids if a.f32_grids is None else a.f32_grids
        f32_fit = fit_grids if a.f32_fit_grids is None else a.f32_fit_grids
        by_n = {r["n"]: r for r in rows64}
        steps = {n: (by_n[n]["runs_1d"], by_n[n]["newton"]) for n in f32_grids if n in by_n}
        r32, rc32 = run_f32([n for n in f32_grids if n in steps], steps, f32_fit, data,
                            a.repeats, a.budget)
        rows32, fits32 = r32["rows"], r32["fits"]
        add_errors(rows32, ref)
    res = finish(rows32, fits32, rc32)
    return res


def aot_compile(path, out_dir, retime_max=48, grids=None):
    """Ahead-of-time compile time of every float64 grid of a results file (cold: each grid
    is a new model structure, and no persistent cache is on); grids up to ``retime_max``
    are also timed again (best of 3), and their solve time becomes the best of both passes."""
    res = json.loads(Path(path).read_text())
    progress(f"AOT compile pass, load {tuple(round(x, 2) for x in os.getloadavg())}")
    for row in res["rows64"]:
        if grids and row["n"] not in grids:
            continue
        model, params = build(row["n"])
        t0 = time.perf_counter()
        couette_solve._precompile(model, params)
        row["compile_aot"] = time.perf_counter() - t0
        msg = ""
        if row["n"] <= retime_max:  # cheap grids: more timed solves, best of both passes
            t = best_of(lambda: couette.solve_couette(model, params), 3, 20.0)
            row["solve_pass1"], row["solve_pass2"] = row["solve"], t.best
            row["solve"] = min(row["solve"], t.best)
            msg = f"; solve {t.best:.3f} s (first pass {row['solve_pass1']:.3f} s)"
        # what the 1D runs of the default guess cost (the bold one fails on this cell)
        _, run1, guess1 = couette_solve._compiled(model.radial())
        Y0, z0 = guess1(params)
        row["t_runs_1d"] = []
        for dt, _steps in row["runs_1d"]:
            t = best_of(lambda: run1(params, Y0, z0, jnp.asarray(dt)), 3, 5.0)
            row["t_runs_1d"].append(t.best)
        msg += ", 1D guess runs " + " + ".join(f"{x:.3f}" for x in row["t_runs_1d"]) + " s"
        progress(f"AOT compile float64 {row['n']:4d}^2: {row['compile_aot']:.1f} s{msg}")
    res["aot_load_end"] = tuple(round(x, 2) for x in os.getloadavg())
    res.setdefault("notes", []).append(
        f"- The *compile AOT* column was measured by a second process right after the run "
        f"(load average at its end {res['aot_load_end']}); that process also timed the "
        f"float64 solves up to {retime_max}² again (up to 3 calls, 20 s budget): their "
        "*solve* is the best of both passes.")
    write_text_atomic(out_dir / "couette_2d_work_precision.json",
                      json.dumps(res, indent=1, default=float))
    res["ref"] = {k: (np.asarray(v) if k in ("common", "profile") else v)
                  for k, v in res["ref"].items()}
    write_text_atomic(out_dir / "couette_2d_work_precision.md", report(res))
    figure(res, out_dir / "couette_2d_work_precision.png")
    return res


def _two_grid_reference(rows64, coarse, fine):
    """Quick runs only: Richardson with an assumed order 2 from two grids."""
    common = np.linspace(max(r["r"][0] for r in rows64), min(r["r"][-1] for r in rows64),
                         N_COMMON)
    k = fine["n"] / coarse["n"]
    Pc, Pf = (np.interp(common, r["r"], r["sqrtT"]) for r in (coarse, fine))
    f = 1.0 / (k**2 - 1.0)
    return dict(common=common, profile=Pf + (Pf - Pc) * f,
                torque=fine["torque"] + (fine["torque"] - coarse["torque"]) * f,
                grids=[coarse["n"], fine["n"]], p_profile=float("nan"),
                p_torque=float("nan"), p_profile_used=2.0, p_torque_used=2.0, check=None)


if __name__ == "__main__":
    main()
