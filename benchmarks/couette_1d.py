"""Benchmark: the 1D microgravity Couette cell — structured Newton cost, baselines, gradients,
work–precision in float64 and float32.

Measured in ONE run on one machine (recorded with the results, see ``_common.py``):

1. structured damped Newton (``gasgrain.solver.solve_structured``, the settings of
   ``couette.solve_couette``) for n = 64 ... 2048 cells: compile time, cold-start solve time
   (best of k), Newton steps; also a warm start from the converged neighbour nu_mean = 0.29;
2. (a) the same Newton with a dense ``jax.jacfwd`` Jacobian + LU (``linear_solver="dense"``),
   same initial guess, same iteration;
3. (b) ``scipy.optimize.root(method="hybr")`` with the exact Jacobian (jitted ``jax.jacfwd``
   of the flattened residual, called from numpy); from the cold guess and from the warm guess;
4. the reverse-mode gradient of L = sum(sqrtT**2) w.r.t. all ``CouetteParams`` through
   ``couette.steady_state``: incl. the cold solve, and the implicit backward pass alone (a
   converged ``Y0, z0`` is passed, so Newton exits after one step);
5. work–precision: errors of the sqrtT profile (interpolated to common points), the mean sqrtT
   and the inner-wall torque against a 4096-cell float64 reference, versus solve time, in
   float64 and float32. The package enables x64 at import and has no float32 solve path, so
   float32 runs in a subprocess (``--_f32-worker``) that switches x64 off after the import and
   evaluates the same residual and Newton in float32 (see the notes written with the results).

Scene: ``microgravity-cell`` (P1 Fig. 2 cell, St = 50, gas dissipation, bump friction) at the
well-behaved point ``material.g0 = torquato``, ``flow.nu_mean = 0.3``, with
``numerics.tol = 1e-8``: the round-off floor of the scaled residual grows like ~3 eps n**2
and exceeds the default tol = 1e-10 at n >~ 2048 (the default solve then stops at
``max_steps``). ``--quick`` runs tiny sizes with bump friction off (fast compile).

    .venv/bin/python benchmarks/couette_1d.py [--quick] [--no-write] [--set KEY=VALUE ...]

Writes ``benchmarks/results/couette_1d.md`` and ``couette_1d_{scaling,work_precision}.png``.
"""

from __future__ import annotations

import argparse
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
    RESULTS_DIR, best_of, best_of_interleaved, compile_aot, ensure_importable, machine_info,
    progress,
)


ensure_importable()
import gasgrain  # noqa: E402
gasgrain.enable_float64()  # import gasgrain changes no JAX setting
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from gasgrain.scenes import couette  # noqa: E402
from gasgrain.scenes.couette import solve as couette_solve  # noqa: E402
from gasgrain.scenes.couette import model_from_scene, params_from_scene  # noqa: E402
from gasgrain.scenes.couette.residual1d import (  # noqa: E402
    initial_guess, make_residual, residual_parts,
)
from gasgrain.scenes.spec import load_scene  # noqa: E402
from gasgrain import solver as _solver  # noqa: E402
from gasgrain.solver import RESULTS, solve_structured  # noqa: E402


SCENE = "microgravity-cell-1d"
POINT = ("material.g0=torquato", "flow.nu_mean=0.3", "numerics.tol=1e-8")
QUICK_EXTRA = ("effects.bump_friction=false",)
WARM_NU = 0.29  # the converged neighbour a warm start begins from
FULL = dict(sizes=[64, 128, 256, 512, 1024, 2048], ref=4096, dense=[64, 128, 256, 512],
            hybr=[64, 128, 256], grad=[256], f32=[64, 128, 256, 512, 1024, 2048],
            repeats=7, budget=10.0, overlap_f32=False, name="full")
QUICK = dict(sizes=[16], ref=16, dense=[16], hybr=[16], grad=[16], f32=[16], repeats=1,
             budget=1.0, overlap_f32=True, name="quick")
N_COMMON = 129  # common points of the profile error


# ----------------------------------------------------------------------------- building blocks
def build(n, overrides):
    sc = load_scene(SCENE, [f"geometry.cells={n}", *overrides])
    return model_from_scene(sc), params_from_scene(sc)


def newton(model, linear_solver="structured", max_steps=None):
    """Jitted ``(params, Y0, z0, dt0) -> NewtonSolution`` with ``solve_couette``'s settings."""
    fn = make_residual(model)
    kw = dict(couette_solve._solver_kwargs(model))
    kw.pop("ptc_dt0")
    if max_steps is not None:
        kw["max_steps"] = int(max_steps)

    @jax.jit
    def run(params, Y0, z0, dt0):
        return solve_structured(fn, Y0, z0, params, ptc_dt0=dt0, linear_solver=linear_solver, **kw)

    return run


def with_param(params, name, value):
    """``params`` with one leaf replaced (same dtype)."""
    old = getattr(params, name)
    return eqx.tree_at(lambda q: getattr(q, name), params, jnp.asarray(value, old.dtype))


def functionals(model, params, Y, z, common):
    """Profile sqrtT at ``common`` points, volume mean of sqrtT, inner-wall torque per unit
    depth 2 pi r_i**2 sigma(r_i) (units rho_s dU**2 d**2), as float64 numpy."""
    parts = residual_parts(Y, z[0], params, model)
    g = model.grid
    sq = np.asarray(jnp.sqrt(parts["state"].T[1:-1]), dtype=np.float64)
    vol = np.asarray(g.volumes, dtype=np.float64)
    sigma0 = float(parts["sigma"][0])
    torque = 2 * math.pi * float(g.momentum_weight(g.faces[0])) * sigma0
    prof = np.interp(common, np.asarray(g.centres[1:-1], dtype=np.float64), sq)
    return dict(profile=prof.tolist(), mean_sqrtT=float((sq * vol).sum() / vol.sum()),
                torque=torque)


def common_points(overrides, n_min):
    model, _ = build(n_min, overrides)
    c = np.asarray(model.grid.centres[1:-1], dtype=np.float64)
    return np.linspace(c[0], c[-1], N_COMMON)


def ok(sol):
    return bool(sol.result == RESULTS.successful)


# ----------------------------------------------------------------------------- the cases
def structured_case(n, overrides, common, reps, budget, warm=True):
    model, params = build(n, overrides)
    Y0, z0 = jax.jit(initial_guess, static_argnums=0)(model, params)
    run = newton(model)
    dt_cold, dt_warm = jnp.asarray(couette.PTC_DT0), jnp.asarray(couette.PTC_DT0_WARM)
    exe, comp = compile_aot(run, params, Y0, z0, dt_cold)
    t = best_of(lambda: exe(params, Y0, z0, dt_cold), reps, budget)
    sol = t.out
    row = dict(n=n, unknowns=(n + 2) * model.n_fields + 1, compile=comp, cold=t.best,
               reps=t.reps, steps=int(sol.steps), ok=ok(sol),
               fnorm=float(sol.residual_norm), **functionals(model, params, sol.Y, sol.z, common))
    ctx = dict(model=model, params=params, Y0=Y0, z0=z0, exe=exe, sol=sol)
    if warm:
        nb = exe(with_param(params, "nu_mean", WARM_NU), Y0, z0, dt_cold)
        tw = best_of(lambda: exe(params, nb.Y, nb.z, dt_warm), reps, budget)
        row.update(warm=tw.best, warm_steps=int(tw.out.steps), warm_ok=ok(tw.out) and ok(nb))
        ctx.update(Yw=nb.Y, zw=nb.z, warm_sol=tw.out)
    progress(f"structured n={n:5d}: compile {comp:5.1f} s, cold {1e3 * t.best:8.2f} ms "
             f"({row['steps']} steps, {'ok' if row['ok'] else 'FAILED'}, |F| {row['fnorm']:.1e})"
             + (f", warm {1e3 * row['warm']:7.2f} ms ({row['warm_steps']} steps)" if warm else ""))
    return row, ctx


def dense_case(ctx, reps, budget):
    model, params, Y0, z0 = (ctx[k] for k in ("model", "params", "Y0", "z0"))
    dt = jnp.asarray(couette.PTC_DT0)
    exe, comp = compile_aot(newton(model, "dense"), params, Y0, z0, dt)
    ts = best_of_interleaved(dict(dense=lambda: exe(params, Y0, z0, dt),
                                  structured=lambda: ctx["exe"](params, Y0, z0, dt)),
                             reps, budget)
    t = ts["dense"]
    diff = float(jnp.max(jnp.abs(t.out.Y - ctx["sol"].Y)))
    row = dict(n=model.grid.n, compile=comp, time=t.best, reps=t.reps, steps=int(t.out.steps),
               ok=ok(t.out), diff=diff, structured=ts["structured"].best)
    progress(f"dense      n={row['n']:5d}: compile {comp:5.1f} s, {1e3 * t.best:10.2f} ms "
             f"({row['steps']} steps; structured {1e3 * row['structured']:.2f} ms), "
             f"max|dY| vs structured {diff:.1e}")
    return row


def hybr_case(ctx, reps, budget):
    import scipy.optimize as so

    model, params = ctx["model"], ctx["params"]
    fn = make_residual(model)
    n2, m = model.grid.n + 2, model.n_fields

    def flat(v, p):
        Fl, Fg = fn(v[: n2 * m].reshape(n2, m), v[n2 * m:], p)
        return jnp.concatenate([Fl.ravel(), Fg])

    v_cold = np.concatenate([np.asarray(ctx["Y0"]).ravel(), np.asarray(ctx["z0"])])
    v_warm = np.concatenate([np.asarray(ctx["Yw"]).ravel(), np.asarray(ctx["zw"])])
    F, c1 = compile_aot(jax.jit(flat), v_cold, params)
    J, c2 = compile_aot(jax.jit(jax.jacfwd(flat)), v_cold, params)
    counts = dict(f=0, j=0)

    def f(v):
        counts["f"] += 1
        return np.asarray(F(v, params))

    def jac(v):
        counts["j"] += 1
        return np.asarray(J(v, params))

    def solve(v0):
        counts.update(f=0, j=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return so.root(f, v0, jac=jac, method="hybr", options=dict(xtol=1e-12))

    tol = model.tol
    out = dict(n=model.grid.n, compile=c1 + c2)
    dt_warm = jnp.asarray(couette.PTC_DT0_WARM)
    tn = None
    for name, v0 in (("cold", v_cold), ("warm", v_warm)):
        if name == "cold":
            t = best_of(lambda: solve(v_cold), 1, budget)
        else:
            ts = best_of_interleaved(dict(
                hybr=lambda: solve(v_warm),
                newton=lambda: ctx["exe"](params, ctx["Yw"], ctx["zw"], dt_warm)), reps, budget)
            t, tn = ts["hybr"], ts["newton"]
        fnorm = float(np.abs(f(t.out.x)).max())
        ftol = tol + tol * float(np.abs(f(v0)).max())  # solve_structured's criterion
        out[name] = dict(time=t.best, nfev=counts["f"] - 2, njev=counts["j"], fnorm=fnorm,
                         ftol=ftol, ok=bool(fnorm <= ftol), message=str(t.out.message))
        if name == "warm":
            ref = ctx["warm_sol"]
            v_ref = np.concatenate([np.asarray(ref.Y).ravel(), np.asarray(ref.z)])
            out[name]["diff"] = float(np.abs(t.out.x - v_ref).max())
            out[name]["newton_fnorm"] = float(ref.residual_norm)
    out["newton_warm"] = tn.best
    w, c = out["warm"], out["cold"]
    progress(f"hybr       n={out['n']:5d}: cold {'converged' if c['ok'] else 'FAILED'} "
             f"(|F| {c['fnorm']:.1e}, {1e3 * c['time']:.0f} ms); warm {1e3 * w['time']:9.2f} ms "
             f"({w['nfev']} f, {w['njev']} J, |F| {w['fnorm']:.1e} <= {w['ftol']:.1e}: {w['ok']})")
    return out


def grad_case(ctx, row, reps, budget):
    """``jax.grad`` of L through the steady state, cold and warm from ONE compilation.

    ``steady`` is ``couette.steady_state`` with the pseudo time step traced rather than chosen
    by ``Y0 is None`` (same residual, settings and implicit adjoint); a cold call passes the
    initial guess and ``PTC_DT0``, a warm one the converged state and ``PTC_DT0_WARM``.
    """
    model, params, sol = ctx["model"], ctx["params"], ctx["sol"]
    fn = make_residual(model)
    kw = dict(couette_solve._solver_kwargs(model))
    kw.pop("ptc_dt0")

    def loss(p, Y, z):
        return jnp.sum(couette.observables(model, p, Y, z)["sqrtT_over_dU"] ** 2)

    def steady(p, Y0, z0, dt0):
        return _solver.steady_state(fn, Y0, z0, p, ptc_dt0=dt0, **kw)[0]

    g = jax.jit(jax.grad(lambda p, Y0, z0, dt0: loss(p, *steady(p, Y0, z0, dt0))))
    dt_cold, dt_warm = jnp.asarray(couette.PTC_DT0), jnp.asarray(couette.PTC_DT0_WARM)
    exe_g, comp = compile_aot(g, params, ctx["Y0"], ctx["z0"], dt_cold)
    exe = ctx["exe"]
    ts = best_of_interleaved(dict(
        forward=lambda: exe(params, ctx["Y0"], ctx["z0"], dt_cold),
        grad=lambda: exe_g(params, ctx["Y0"], ctx["z0"], dt_cold),
        backward=lambda: exe_g(params, sol.Y, sol.z, dt_warm)), max(reps, 3), budget)
    tc, tw, fwd = ts["grad"], ts["backward"], ts["forward"].best
    # independent check of one component: central difference of L in e (compiled solves)
    dt = dt_warm
    h = 1e-5

    def L_at(de):
        p = with_param(params, "e", params.e + de)
        s = exe(p, sol.Y, sol.z, dt)
        return float(loss(p, s.Y, s.z))

    fd = (L_at(h) - L_at(-h)) / (2 * h)
    ge = float(tc.out.e)
    a, b = (np.concatenate([np.ravel(x) for x in jax.tree.leaves(t.out)]) for t in (tc, tw))
    agree = float(np.abs(a - b).max() / np.abs(b).max())
    out = dict(n=model.grid.n, compile=comp, forward=fwd, grad=tc.best,
               backward=tw.best, adjoint_est=tc.best - fwd, fd_rel=abs(ge - fd) / abs(fd),
               cold_vs_warm=agree, finite=bool(np.all(np.isfinite(a))), n_params=int(a.size))
    progress(f"gradient   n={out['n']:5d}: grad incl. solve {1e3 * tc.best:.2f} ms "
             f"({tc.best / fwd:.2f}x solve), backward alone {1e3 * tw.best:.2f} ms "
             f"({tw.best / fwd:.2f}x), dL/de vs central difference {out['fd_rel']:.1e}")
    return out


# ----------------------------------------------------------------------------- float32
def f32_worker(spec_path, out_path):
    """Subprocess entry: the same residual and Newton with x64 switched off (float32).

    The scaled residual cannot certify convergence in float32 (its round-off floor, ~3 eps n**2,
    reaches the initial residual near n = 2048), so each float32 solve takes the same number
    of Newton steps as the float64 solve at that n (``max_steps`` = the float64 count).
    """
    jax.config.update("jax_enable_x64", False)
    warnings.filterwarnings("ignore", message=".*Explicitly requested dtype.*")
    spec = json.loads(Path(spec_path).read_text())
    common = np.asarray(spec["common"])
    rows = []
    for n in spec["sizes"]:
        model, params = build(n, [*spec["overrides"], "numerics.precision=float32"])
        Y0, z0 = jax.jit(initial_guess, static_argnums=0)(model, params)
        dt = jnp.asarray(couette.PTC_DT0, jnp.float32)
        exe, comp = compile_aot(newton(model, max_steps=spec["steps"][str(n)]), params, Y0, z0, dt)
        t = best_of(lambda: exe(params, Y0, z0, dt), spec["repeats"], spec["budget"])
        sol = t.out
        if sol.Y.dtype != jnp.float32:
            raise RuntimeError(f"float32 worker produced {sol.Y.dtype}")
        fin = bool(np.all(np.isfinite(np.asarray(sol.Y))))
        rows.append(dict(n=n, compile=comp, cold=t.best, reps=t.reps, steps=int(sol.steps),
                         fnorm=float(sol.residual_norm), finite=fin, dtype=str(sol.Y.dtype),
                         **functionals(model, params, sol.Y, sol.z, common)))
        progress(f"float32    n={n:5d}: compile {comp:5.1f} s, {1e3 * t.best:8.2f} ms "
                 f"({rows[-1]['steps']} steps, |F| {rows[-1]['fnorm']:.1e})")
    Path(out_path).write_text(json.dumps(rows))


def start_f32(sizes, overrides, common, steps, reps, budget):
    """Launch the float32 worker; :func:`finish_f32` waits for it and returns its rows."""
    tmp = tempfile.TemporaryDirectory()
    spec, out = Path(tmp.name) / "spec.json", Path(tmp.name) / "out.json"
    spec.write_text(json.dumps(dict(sizes=sizes, overrides=list(overrides), common=list(common),
                                    steps=steps, repeats=reps, budget=budget)))
    proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--_f32-worker",
                             str(spec), str(out)], env=dict(os.environ))
    return proc, tmp, out


def finish_f32(handle):
    proc, tmp, out = handle
    try:
        if proc.wait() != 0:
            raise RuntimeError(f"float32 worker failed with exit code {proc.returncode}")
        return json.loads(out.read_text())
    finally:
        tmp.cleanup()


# ----------------------------------------------------------------------------- the run
def errors(row, ref):
    prof = np.asarray(row["profile"])
    rp = np.asarray(ref["profile"])
    return dict(err_profile=float(np.abs(prof - rp).max() / np.abs(rp).max()),
                err_mean=abs(row["mean_sqrtT"] / ref["mean_sqrtT"] - 1),
                err_torque=abs(row["torque"] / ref["torque"] - 1))


def run(cfg, overrides, float32=True):
    t_start = time.perf_counter()
    info = machine_info()
    progress(f"couette_1d: {SCENE} with {' '.join(overrides)}; {info['cpu']}, "
             f"{info['logical_cpus']} CPUs, jax {info['jax']}")
    reps, budget = cfg["repeats"], cfg["budget"]
    sizes = sorted(set(cfg["sizes"]) | set(cfg["dense"]) | set(cfg["hybr"]) | set(cfg["grad"]))
    common = common_points(overrides, min(sizes + [cfg["ref"]] + cfg["f32"]))
    rows, ctxs = [], {}
    for n in sizes:
        row, ctxs[n] = structured_case(n, overrides, common, reps, budget)
        rows.append(row)
    _round_robin(rows, ctxs, reps, budget)
    if cfg["ref"] in ctxs:  # (--quick) the reference is one of the sizes
        ref = dict(next(r for r in rows if r["n"] == cfg["ref"]))
    else:
        ref, _ = structured_case(cfg["ref"], overrides, common, 1, budget, warm=False)
    for r in rows:
        r.update(errors(r, ref))
    by_n = {r["n"]: r for r in rows}
    f32, handle = [], None
    if float32 and cfg["f32"]:
        steps = {str(n): by_n[n]["steps"] if n in by_n else 60 for n in cfg["f32"]}
        launch = lambda: start_f32(cfg["f32"], overrides, common, steps, reps, budget)  # noqa: E731
        if cfg["overlap_f32"]:  # --quick: run it beside the rest (its timings mean nothing)
            handle = launch()
    try:
        dense = [dense_case(ctxs[n], min(reps, 3), 2 * budget) for n in cfg["dense"]]
        hybr = [hybr_case(ctxs[n], min(reps, 3), 2 * budget) for n in cfg["hybr"]]
        grad = [grad_case(ctxs[n], by_n[n], reps, budget) for n in cfg["grad"]]
    except BaseException:
        if handle is not None:
            handle[0].kill()
            handle[0].wait()
            handle[1].cleanup()
        raise
    f32_error = None
    if float32 and cfg["f32"]:
        try:
            f32 = finish_f32(handle or launch())
        except RuntimeError as exc:  # keep the float64 results of a long run
            if cfg["name"] == "quick":
                raise
            f32_error = str(exc)
            progress(f"float32 part skipped: {exc}")
        for r in f32:
            r.update(errors(r, ref))
    for r in rows + [ref] + f32:
        r.pop("profile", None)
    return dict(info=info, overrides=list(overrides), cfg=cfg, rows=rows, ref=ref, dense=dense,
                hybr=hybr, grad=grad, f32=f32, f32_error=f32_error,
                wall_s=time.perf_counter() - t_start,
                load_end=tuple(round(x, 2) for x in os.getloadavg()))


def _round_robin(rows, ctxs, reps, budget):
    """Time the cold and warm solves of all sizes again, in turn (n = 64, 128, ..., 64, ...),
    and keep the best of both passes: a ratio between sizes is then not biased by a change
    of machine load between the blocks of the first pass."""
    dt_cold, dt_warm = jnp.asarray(couette.PTC_DT0), jnp.asarray(couette.PTC_DT0_WARM)
    fns = {}
    for r in rows:
        c = ctxs[r["n"]]
        fns[("cold", r["n"])] = lambda c=c: c["exe"](c["params"], c["Y0"], c["z0"], dt_cold)
        fns[("warm", r["n"])] = lambda c=c: c["exe"](c["params"], c["Yw"], c["zw"], dt_warm)
    ts = best_of_interleaved(fns, reps, budget * len(rows))
    for r in rows:
        for kind in ("cold", "warm"):
            r[kind] = min(r[kind], ts[(kind, r["n"])].best)
    progress("round robin: " + ", ".join(f"n={r['n']} {1e3 * r['cold']:.1f} ms" for r in rows))


# ----------------------------------------------------------------------------- report
def targets(res):
    by_n = {r["n"]: r for r in res["rows"]}
    dn = {d["n"]: d for d in res["dense"]}
    hb = {h["n"]: h for h in res["hybr"]}
    lin = by_n[1024]["cold"] / by_n[128]["cold"] if {128, 1024} <= set(by_n) else None
    den = dn[512]["time"] / dn[512]["structured"] if 512 in dn else None
    hyb = hb[256]["warm"]["time"] / hb[256]["newton_warm"] if 256 in hb else None
    g = res["grad"][0] if res["grad"] else None
    return [
        ("structured solve time(1024) / time(128), cold start", lin, 12.0, False),
        ("dense jacfwd+LU / structured at n = 512", den, 20.0, True),
        ("scipy hybr / structured at n = 256 (warm start)", hyb, 100.0, True),
        (f"implicit backward pass / forward solve (n = {g['n'] if g else '-'})",
         g["backward"] / g["forward"] if g else None, 0.5, False),
    ]


def report(res) -> str:
    from _common import fmt, machine_markdown, markdown_table, met

    ms = lambda s: fmt(1e3 * s, ".2f")  # noqa: E731
    cfg, ref = res["cfg"], res["ref"]
    lines = ["# 1D Couette cell: structured Newton performance", "",
             "Generated by `benchmarks/couette_1d.py`"
             + (" --quick" if cfg["name"] == "quick" else "") + f"; all numbers from one run "
             f"({res['wall_s'] / 60:.1f} min, compiles included).", ""]
    lines += machine_markdown(res["info"])
    lines += [f"- load average (1, 5, 15 min) at the end: {res['load_end']} (other processes "
              "shared the CPUs when this is above the number of CPUs: best-of-k times, and "
              "ratios from interleaved calls, limit the bias)"]
    lines += [
        f"- scene `{SCENE}` with `{' '.join(res['overrides'])}` (St = 50, gas dissipation, "
        "curvature, large slip" + (", bump friction off" if "effects.bump_friction=false"
                                   in res["overrides"] else ", bump friction") + ")",
        "- times: best of k calls of the ahead-of-time compiled solve (`lower().compile()`, "
        "reported separately), each ended by `block_until_ready` (structured sweep: best of a "
        "first pass per size and a round-robin pass over all sizes); cold = from "
        "`initial_guess` with pseudo-transient continuation (as `solve_couette`), warm = from "
        f"the converged state at nu_mean = {WARM_NU} (as a continuation step)", "",
        "## Targets", ""]
    lines += markdown_table(["quantity", "measured", "target", "status"], [
        (name, fmt(v, ".3g"), ("<= " if not hi else ">= ") + f"{t:g}", met(v, t, hi))
        for name, v, t, hi in targets(res)])
    lines += ["", "## Structured Newton (float64)", ""]
    lines += markdown_table(
        ["n", "unknowns", "compile [s]", "cold [ms]", "steps", "converged", "final |F|",
         "warm [ms]", "warm steps", "us / (step cell)"],
        [(r["n"], r["unknowns"], fmt(r["compile"], ".1f"), ms(r["cold"]), r["steps"],
          r["ok"], fmt(r["fnorm"], ".1e"), ms(r["warm"]), r["warm_steps"],
          fmt(1e6 * r["cold"] / (r["steps"] * r["n"]), ".2f")) for r in res["rows"]])
    lines += [f"", f"Reference: n = {ref['n']}, compile {ref['compile']:.1f} s, solve "
              f"{1e3 * ref['cold']:.1f} ms, {ref['steps']} steps, converged {ref['ok']}, "
              f"|F| = {ref['fnorm']:.1e}.", "", "## (a) Dense jacfwd + LU Newton", ""]
    by_n = {r["n"]: r for r in res["rows"]}
    lines += markdown_table(
        ["n", "compile [s]", "dense [ms]", "structured [ms]", "dense / structured", "steps",
         "max abs diff Y"],
        [(d["n"], fmt(d["compile"], ".1f"), ms(d["time"]), ms(d["structured"]),
          fmt(d["time"] / d["structured"], ".1f"), d["steps"], fmt(d["diff"], ".1e"))
         for d in res["dense"]])
    lines += ["", "## (b) scipy.optimize.root(method='hybr'), exact jitted Jacobian", ""]
    lines += markdown_table(
        ["n", "compile F+J [s]", "cold start", "warm hybr [ms]", "f / J calls",
         "warm structured [ms]", "hybr / structured", "final |F| hybr / Newton (tol)",
         "max abs diff"],
        [(h["n"], fmt(h["compile"], ".1f"),
          ("converged" if h["cold"]["ok"] else f"fails (|F| = {h['cold']['fnorm']:.2g})"),
          ms(h["warm"]["time"]), f"{h['warm']['nfev']} / {h['warm']['njev']}",
          ms(h["newton_warm"]), fmt(h["warm"]["time"] / h["newton_warm"], ".0f"),
          f"{h['warm']['fnorm']:.1e} / {h['warm']['newton_fnorm']:.1e} "
          f"({h['warm']['ftol']:.1e})", fmt(h["warm"]["diff"], ".1e")) for h in res["hybr"]])
    lines += ["", "## Reverse-mode gradient of L = sum(sqrtT^2) w.r.t. all parameters", ""]
    lines += markdown_table(
        ["n", "parameters", "compile [s]", "forward solve [ms]",
         "grad incl. solve [ms]", "ratio", "grad - solve [ms]", "backward alone [ms]",
         "ratio", "dL/de vs central diff.", "cold vs warm grad"],
        [(g["n"], g["n_params"], fmt(g["compile"], ".1f"),
          ms(g["forward"]), ms(g["grad"]), fmt(g["grad"] / g["forward"], ".2f"),
          ms(g["adjoint_est"]), ms(g["backward"]), fmt(g["backward"] / g["forward"], ".2f"),
          fmt(g["fd_rel"], ".1e"), fmt(g["cold_vs_warm"], ".1e")) for g in res["grad"]])
    lines += ["", f"## Work–precision (reference: float64, n = {ref['n']})", ""]
    lines += markdown_table(
        ["n", "dtype", "solve [ms]", "steps", "final |F|", "err sqrtT profile",
         "err mean sqrtT", "err inner torque"],
        [(r["n"], dt, ms(r["cold"]), r["steps"], fmt(r["fnorm"], ".1e"),
          fmt(r["err_profile"], ".2e"), fmt(r["err_mean"], ".2e"), fmt(r["err_torque"], ".2e"))
         for dt, rs in (("float64", res["rows"]), ("float32", res["f32"])) for r in rs])
    if res.get("f32_error"):
        lines += ["", f"The float32 part failed: {res['f32_error']} (see the log)."]
    lines += ["", "Errors are relative: max over 129 common points of |sqrtT - sqrtT_ref| / "
              "max sqrtT_ref (linear interpolation of cell values), and |X / X_ref - 1| for the "
              "volume-mean sqrtT and the inner-wall torque 2 pi r_i^2 sigma(r_i).", "",
              "## Notes", "", *NOTES, ""]
    return "\n".join(lines)


NOTES = [
    "- Tolerance: `numerics.tol = 1e-8` instead of the default 1e-10. The round-off floor of "
    "the scaled max-norm residual grows like ~3 eps n^2 (second differences over cells of width "
    "W/n, r ~ 110 d); at n = 2048 it is ~2.5e-9 in float64, above the default criterion "
    "1e-10 (1 + |F0|), and the default solve runs to `max_steps` although its iterate stopped "
    "changing. The step-size test of `solve_structured` cannot rescue it under "
    "pseudo-transient continuation: it only applies once dt = `ptc_dt_max` = 1e12.",
    "- (a) uses the same damped Newton and initial guess; only the linear algebra differs.",
    "- (b) from the cold guess, hybr (no continuation) stalls; the comparison therefore uses "
    "the warm guess for both solvers; hybr's `xtol = 1e-12`, and its result is checked against "
    "`solve_structured`'s criterion |F| <= tol (1 + |F(y0)|).",
    "- Gradient: `jax.grad` through the implicit steady state of `couette.steady_state` "
    "(`gasgrain.solver.steady_state` with its settings; the pseudo time step is an argument, "
    "so one compilation serves both calls). 'grad incl. solve' starts from the cold guess; "
    "'backward alone' passes the converged Y0, z0, so Newton stops at once (its residual "
    "already meets the tolerance) and the time is one residual evaluation plus the implicit "
    "(adjoint) solve; 'grad - solve' subtracts the forward "
    "solve time. The central difference of dL/de (h = 1e-5) is an independent check.",
    "- float32: the package switches x64 on at import and `numerics.precision = float32` is "
    "not implemented by the residual, so float32 runs in a subprocess that turns x64 off after "
    "the import and evaluates the same residual and Newton (float64 constants are truncated to "
    "float32). Its residual cannot certify convergence (floor ~3 eps n^2 reaches |F0| near "
    "n = 2048), so each float32 solve takes the float64 solve's number of Newton steps.",
]


def figures(res, out_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    rows = res["rows"]
    n = np.array([r["n"] for r in rows])
    ax.loglog(n, [r["cold"] for r in rows], "o-", label="structured Newton, cold")
    ax.loglog(n, [r["warm"] for r in rows], "s-", label="structured Newton, warm")
    if res["dense"]:
        ax.loglog([d["n"] for d in res["dense"]], [d["time"] for d in res["dense"]], "^-",
                  label="dense jacfwd + LU Newton, cold")
    if res["hybr"]:
        ax.loglog([h["n"] for h in res["hybr"]], [h["warm"]["time"] for h in res["hybr"]],
                  "v-", label="scipy hybr (exact J), warm")
    if res["grad"]:
        ax.loglog([g["n"] for g in res["grad"]], [g["backward"] for g in res["grad"]], "D",
                  label="implicit backward pass")
    ax.loglog(n, rows[0]["cold"] * n / n[0], "k:", lw=1, label="O(n)")
    ax.set_xlabel("cells n")
    ax.set_ylabel("wall time [s]")
    ax.set_title(f"1D Couette cell, {res['info']['cpu']}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "couette_1d_scaling.png", dpi=120)
    plt.close(fig)

    keys = (("err_profile", "sqrtT profile (max norm)"), ("err_mean", "mean sqrtT"),
            ("err_torque", "inner-wall torque"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4), sharex=True)
    for ax, (k, title) in zip(axes, keys):
        for label, rs, mk in (("float64", res["rows"], "o-"), ("float32", res["f32"], "s--")):
            pts = [(r["cold"], r[k], r["n"]) for r in rs if r[k] > 0]
            if pts:
                t, e, nn = zip(*pts)
                ax.loglog(t, e, mk, label=label)
                for ti, ei, ni in pts:
                    ax.annotate(str(ni), (ti, ei), fontsize=7, xytext=(3, 3),
                                textcoords="offset points")
        ax.set_title(f"{title} vs n = {res['ref']['n']}", fontsize=9)
        ax.set_xlabel("solve time [s]")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.grid(True, which="both", lw=0.3)
    axes[0].set_ylabel("relative error")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "couette_1d_work_precision.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes, bump friction off")
    ap.add_argument("--no-write", action="store_true", help="print only; write no files")
    ap.add_argument("--no-float32", action="store_true", help="skip the float32 subprocess")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra scene override (repeatable)")
    for k in ("sizes", "dense", "hybr", "grad", "f32"):
        ap.add_argument(f"--{k}", type=int, nargs="*", default=None)
    ap.add_argument("--ref", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out-dir", type=Path, default=RESULTS_DIR)
    ap.add_argument("--_f32-worker", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._f32_worker:
        return f32_worker(*a._f32_worker)
    cfg = dict(QUICK if a.quick else FULL)
    for k in ("sizes", "dense", "hybr", "grad", "f32", "ref", "repeats"):
        if getattr(a, k) is not None:
            cfg[k] = getattr(a, k)
    if not cfg["sizes"]:
        ap.error("--sizes needs at least one size")
    overrides = list(POINT) + (list(QUICK_EXTRA) if a.quick else []) + a.set
    res = run(cfg, overrides, float32=not a.no_float32)
    text = report(res)
    print(text)
    if not a.no_write:
        from _common import write_text_atomic

        write_text_atomic(a.out_dir / "couette_1d.md", text)
        figures(res, a.out_dir)
        progress(f"wrote {a.out_dir / 'couette_1d.md'} and couette_1d_*.png")
    return res


if __name__ == "__main__":
    main()
