"""Benchmark: posterior sampling on the 1D dilute cell (issue "The full posterior", Performance).

In one run, on one device, on ``microgravity-cell-dilute`` (nu_mean = 0.05, St = 50) at
``--cells`` (64) cells with synthetic data (2 % noise):

1. **Gradient cost**: one log-density value (a warm steady solve) against value and implicit
   gradient (the same solve plus the adjoint), both jitted, best of k; target: the gradient
   costs <= 0.5 of the warm solve.
2. **ESS per second**, NUTS against random-walk Metropolis on the same log density (the same
   chains, warm starts, priors; RWM with a Gaussian proposal whose covariance and scale are
   adapted in the same windowed warm-up, towards acceptance 0.234), for ``rdiss_scale``
   alone and for ``(rdiss_scale, e)`` (the ridge); ESS is the smallest bulk ESS over the
   parameters, seconds are those of the sampling phase. Target: NUTS >= 10x on the ridge.
3. **Forward solves to a posterior within 10 %** for ``rdiss_scale``: the running mean and sd
   of ln rdiss_scale against the exact posterior (quadrature of the likelihood on a grid, in
   place of a long reference run), |mean - ref| <= 0.1 sd_ref and |sd/sd_ref - 1| <= 0.1 from
   then on; NUTS (solves counted from the start, warm-up included) against the GrainLearning-
   style iterative SMC of ``benchmarks/smc_baseline.py`` (64 members per iteration).
4. **The ridge** ``(rdiss_scale, e)`` with the dissipation coordinates of
   :mod:`inference.reparam` (u = ln total dissipation, s = position along the ridge between
   the prior's walls; weights from the Gauss-Newton matrix at the least-squares point):
   NUTS in (u, s) against RWM given the **same sampling wall time**, RWM both in the fit's
   coordinates (ln R, logit e) and in (u, s), and NUTS in the fit's coordinates (the run of
   the previous results file, again with the same time). The reference posterior is
   quadrature on a grid in (u, s) (the density there is smooth: a narrow Gaussian in u times
   a logistic-like profile in s), and the forward solves to reach mean and sd of ln R and
   logit e within 10 % of it are counted for NUTS (u, s) and for the SMC baseline.

Writes ``benchmarks/results/posterior_1d.md`` and ``posterior_1d.json``. Usage:
``python benchmarks/posterior_1d.py [--cells 64] [--out PATH]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gasgrain  # noqa: F401  (float64)
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS_DIR, machine_info, machine_markdown  # noqa: E402
from smc_baseline import smc  # noqa: E402

from gasgrain.scenes.couette import model_from_scene, params_from_scene  # noqa: E402
from gasgrain.scenes.spec import load_scene  # noqa: E402
from inference import fit as fitmod, measured, posterior  # noqa: E402
from inference.priors import priors_for, support  # noqa: E402


def _best(fn, k=7):
    ts = []
    for _ in range(k):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t)
    return min(ts), float(np.median(ts))


def gradient_cost(model, params, data, fit, names):
    pri = priors_for(names)
    ld = posterior.LogDensity(model, tuple(names), pri)
    prob = posterior._problem(ld, params, data, fit.Y, fit.z)
    prob = posterior.Problem(*(jnp.asarray(a) for a in prob))
    Y0, z0 = jnp.asarray(fit.Y), jnp.asarray(fit.z)
    th_hat, cov = posterior.laplace_from_fit(fit, names)
    th = jnp.asarray(th_hat + np.sqrt(np.diag(cov)))  # one posterior sd away: a real warm start
    value = jax.jit(lambda t: ld.loglik(t, Y0, z0, params, prob)[0])
    vgrad = jax.jit(jax.value_and_grad(lambda t: ld.loglik(t, Y0, z0, params, prob)[0]))
    value(th).block_until_ready()
    vgrad(th)[0].block_until_ready()
    tv, tvm = _best(lambda: value(th))
    tg, tgm = _best(lambda: vgrad(th)[0])
    return dict(value_s=tv, value_and_grad_s=tg, gradient_over_solve=(tg - tv) / tv,
                value_median_s=tvm, value_and_grad_median_s=tgm)


def ess_rate(res):
    s = res.summary()
    return s["ess_min"], s["ess_min"] / res.timing["sampling_s"], s


def _within(mean, sd, ref_mean, ref_sd):
    mean, sd = np.atleast_1d(mean), np.atleast_1d(sd)
    return bool(np.all(np.abs(mean - ref_mean) <= 0.1 * np.asarray(ref_sd)) and
                np.all(np.abs(sd / np.asarray(ref_sd) - 1) <= 0.1))


def smc_solves_to_accuracy(model, params, data, names, fit, lo, hi, ref_mean, ref_sd,
                           max_iter):
    """Iterative SMC (64 members) on the log density of ``names`` warm from ``fit``, stopped
    three iterations after it is within 10 % of the reference; returns the forward solves of
    the first iteration from which every later one is within 10 % (None if never) and the
    iteration records."""

    def logpost(x):
        v, _, okk = posterior.log_density_at(model, params, data, names, x, (fit.Y, fit.z),
                                             chains=2)
        return v, okk

    hist = []

    def stop(rec):
        hist.append(rec)
        good = [h for h in hist if h["mean"] is not None and
                _within(h["mean"], h["sd"], ref_mean, ref_sd)]
        return len(good) >= 3

    recs = smc(logpost, lo, hi, n=64, seed=0, max_iter=max_iter, callback=stop)
    for i, h in enumerate(recs):
        if all(r["mean"] is not None and _within(r["mean"], r["sd"], ref_mean, ref_sd)
               for r in recs[i:]):
            return h["solves"], recs
    return None, recs


def solves_to_accuracy_nuts(res, ref_mean, ref_sd, warm_solves):
    """Forward solves (warm-up included) after which the running mean and sd of theta (every
    parameter) stay within 10 % of the reference."""
    th = res.theta  # (chains, draws, p)
    per_draw = (res.n_leapfrog + 1).sum(axis=0)  # leapfrog evaluations + the re-anchoring
    cum = warm_solves + np.cumsum(per_draw)
    ok_at = []
    for k in range(2, th.shape[1] + 1):
        x = th[:, :k].reshape(-1, th.shape[2])
        ok_at.append(_within(x.mean(0), x.std(0, ddof=1), ref_mean, ref_sd))
    ok_at = np.array(ok_at)
    bad = np.flatnonzero(~ok_at)
    first = 0 if bad.size == 0 else bad[-1] + 1  # from then on, within 10 %
    if first >= ok_at.size:
        return None
    return int(cum[first + 1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--out", default=str(RESULTS_DIR / "posterior_1d.md"))
    ap.add_argument("--ridge-draws", type=int, default=400)
    ap.add_argument("--ridge-warmup", type=int, default=200)
    ap.add_argument("--smc-max-iter", type=int, default=30)
    ap.add_argument("--skip-nuts-theta", action="store_true",
                    help="skip NUTS in (ln R, logit e) on the ridge (slow: tree depth)")
    ap.add_argument("--ridge-only", action="store_true",
                    help="only the ridge (sections 1-3 are not run)")
    args = ap.parse_args(argv)
    t_all = time.perf_counter()
    info = machine_info()
    sc = load_scene("microgravity-cell-dilute", [f"geometry.cells={args.cells}"])
    model, params = model_from_scene(sc), params_from_scene(sc)
    data = measured.synthesize(model, params, 0.02, 1)
    out = dict(machine=info, cells=args.cells, scene=sc.name, noise=0.02,
               ridge_warmup=args.ridge_warmup)

    runs = {}
    if not args.ridge_only:
        # --- 1 and 2: rdiss_scale alone
        one = ("rdiss_scale",)
        fit1 = fitmod.fit_profile(model, params, data, one)
        out["gradient"] = g = gradient_cost(model, params, data, fit1, one)
        print(f"gradient/solve = {g['gradient_over_solve']:.3f}", flush=True)
        for alg, kw in (("nuts", dict(draws=400, warmup=100)), ("rwm", dict(draws=2000,
                                                                            warmup=400))):
            r = posterior.sample(model, params, data, one, chains=2, seed=1, algorithm=alg,
                                 fit=fit1, **kw)
            ess, rate, s = ess_rate(r)
            runs[("one", alg)] = r
            out[f"one_{alg}"] = dict(ess=ess, ess_per_s=rate, sampling_s=r.timing["sampling_s"],
                                     forward_solves=s["forward_solves"],
                                     failed_solves=s["failed_solves"], rhat=s["rhat_max"],
                                     mean_leapfrog=s["mean_leapfrog_steps"],
                                     divergences=s["divergences"],
                                     mean=s["params"]["rdiss_scale"]["mean"],
                                     sd=s["params"]["rdiss_scale"]["sd"])
            print(alg, out[f"one_{alg}"], flush=True)

        # --- 3: solves to 10 % for rdiss_scale alone (exact reference by quadrature)
        th_hat = np.log(fit1.values[0])
        s_th = fit1.stderr[0] / fit1.values[0]
        grid = th_hat + np.linspace(-7, 7, 141) * s_th
        lp, _, ok = posterior.log_density_at(model, params, data, one, grid[:, None],
                                             (fit1.Y, fit1.z), chains=2)
        w = np.where(ok, np.exp(lp - lp[ok].max()), 0.0)
        Z = np.trapezoid(w, grid)
        ref_mean = np.trapezoid(w * grid, grid) / Z
        ref_sd = np.sqrt(np.trapezoid(w * (grid - ref_mean) ** 2, grid) / Z)
        nuts = posterior.sample(model, params, data, one, chains=2, seed=2, fit=fit1, draws=200,
                                warmup=40)
        warm_solves = nuts.counts["forward_solves"] - int((nuts.n_leapfrog + 1).sum())
        n_nuts = solves_to_accuracy_nuts(nuts, ref_mean, ref_sd, warm_solves)
        lo, hi = support(priors_for(one)[0])

        n_smc, recs = smc_solves_to_accuracy(model, params, data, one, fit1, [lo], [hi],
                                             [ref_mean], [ref_sd], max_iter=25)
        out["accuracy"] = dict(ref_mean_ln_rdiss=ref_mean, ref_sd_ln_rdiss=ref_sd,
                               nuts_solves=n_nuts, nuts_warmup_solves=warm_solves,
                               smc_solves=n_smc, smc_history=recs)
        print("accuracy", {k: v for k, v in out["accuracy"].items() if k != "smc_history"},
              flush=True)

    # --- 4: the ridge (rdiss_scale, e)
    out["ridge"] = ridge(model, params, data, args, runs)
    from inference.posterior_plots import corner_plot

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig = Path(args.out).with_name(Path(args.out).stem + "_ridge.png")
    corner_plot(runs[("two", "nuts_uv")], str(fig),
                title=f"{sc.name}, {args.cells} cells: NUTS in (u, s) on the (rdiss_scale, e) "
                      "ridge")
    out["load_avg_end"] = [round(x, 2) for x in __import__("os").getloadavg()]
    out["total_s"] = time.perf_counter() - t_all
    Path(args.out).with_suffix(".json").write_text(json.dumps(out, indent=1, default=float))
    Path(args.out).write_text(_markdown(out))
    print(Path(args.out).read_text())


def _summ(r, names):
    ess, rate, s = ess_rate(r)
    return dict(ess=ess, ess_per_s=rate, sampling_s=r.timing["sampling_s"],
                warmup_s=r.timing["warmup_s"], draws=r.draws,
                forward_solves=s["forward_solves"], failed_solves=s["failed_solves"],
                rhat=s["rhat_max"], mean_leapfrog=s["mean_leapfrog_steps"],
                divergences=s["divergences"],
                ess_each={n: s["params"][n]["ess_bulk"] for n in names},
                rhat_each={n: s["params"][n]["rhat"] for n in names},
                mean={n: s["params"][n]["mean"] for n in names},
                sd={n: s["params"][n]["sd"] for n in names},
                theta_mean=r.theta.reshape(-1, len(names)).mean(0).tolist(),
                theta_sd=r.theta.reshape(-1, len(names)).std(0, ddof=1).tolist())


def ridge_reference(model, params, data, names, fit, rp, n_u=41, n_s=81):
    """Mean and sd of theta = (ln R, logit e) by quadrature of the posterior density in
    (u, s), pi_phi = pi_theta(theta(phi)) |det dtheta/dphi|, on a grid: u within +-8 of its
    Laplace sd around the fit (the band), s on [-14, 14] (the logistic-like profile along the
    ridge). Each point is one warm solve from the fit's state."""
    import jax.numpy as jnp
    from inference.reparam import _gauss_newton_rq

    F = _gauss_newton_rq(model, params, data, names, fit, posterior.forward.COUETTE,
                         "sqrtT_over_dU", rp.power)
    ab = np.exp([rp.ln_a, rp.ln_b])
    # sd of u = ln(aR + bq) ~ sd of aR + bq at the fit (aR + bq = 1 there)
    sd_u = 1.0 / np.sqrt(ab @ F @ ab / (ab @ ab) ** 2)
    us = np.linspace(-8, 8, n_u) * sd_u
    ss = np.linspace(-14, 14, n_s)
    U, S = np.meshgrid(us, ss, indexing="ij")
    phi = np.stack([U.ravel(), S.ravel()], -1)
    th = np.asarray(rp.to_theta(jnp.asarray(phi)))
    valid = np.asarray(rp.valid(jnp.asarray(phi)))
    lp, _, ok = posterior.log_density_at(model, params, data, names, th[valid],
                                         (fit.Y, fit.z), chains=2)
    full = np.full(phi.shape[0], -np.inf)
    full[valid] = np.where(ok, lp, -np.inf)
    full = full + np.asarray(rp.log_det(jnp.asarray(phi)))
    w = np.exp(full - full[np.isfinite(full)].max())
    w[~np.isfinite(w)] = 0.0
    w = w / w.sum()
    mean = w @ th
    sd = np.sqrt(w @ (th - mean) ** 2)
    vals = np.column_stack([np.exp(th[:, 0]), 1 / (1 + np.exp(-th[:, 1]))])
    vmean = w @ vals
    vsd = np.sqrt(w @ (vals - vmean) ** 2)
    W2 = w.reshape(U.shape)
    edge = float(W2[[0, -1], :].sum() + W2[:, [0, -1]].sum())
    return dict(theta_mean=mean.tolist(), theta_sd=sd.tolist(), value_mean=vmean.tolist(),
                value_sd=vsd.tolist(), sd_u=float(sd_u), points=int(valid.sum()),
                failed=int((~ok).sum()), weight_on_grid_edge=edge)


def ridge(model, params, data, args, runs):
    from inference import reparam

    two = ("rdiss_scale", "e")
    t0 = time.perf_counter()
    fit2 = fitmod.fit_profile(model, params, data, two)
    rp = reparam.dissipation(model, params, data, two, fit2)
    o = dict(fit=dict(values=fit2.values.tolist(), converged=fit2.converged,
                      message=fit2.message, solves=fit2.n_forward_solves,
                      seconds=time.perf_counter() - t0), reparam=rp.to_dict(two))
    print("ridge fit", o, flush=True)
    nuts = posterior.sample(model, params, data, two, chains=2, seed=1, fit=fit2, reparam=rp,
                            draws=args.ridge_draws, warmup=args.ridge_warmup, dense=False)
    runs[("two", "nuts_uv")] = nuts
    o["nuts_uv"] = _summ(nuts, two)
    print("nuts (u, s)", o["nuts_uv"], flush=True)
    budget = nuts.timing["sampling_s"]
    o["budget_s"] = budget
    todo = [("rwm_theta", "rwm", "none", 600), ("rwm_uv", "rwm", rp, 600)]
    if not args.skip_nuts_theta:
        todo.append(("nuts_theta", "nuts", "none", 150))
    for key, alg, rpk, warm in todo:
        r = posterior.sample(model, params, data, two, chains=2, seed=1, algorithm=alg,
                             fit=fit2, reparam=rpk, draws=10**6, warmup=warm,
                             max_sampling_s=budget, dense=(rpk == "none"))
        runs[("two", key)] = r
        o[key] = _summ(r, two)
        print(key, o[key], flush=True)
    # reference by quadrature, and solves to 10 %
    t0 = time.perf_counter()
    ref = ridge_reference(model, params, data, two, fit2, rp)
    ref["seconds"] = time.perf_counter() - t0
    o["reference"] = ref
    print("ridge reference", ref, flush=True)
    rm, rs = np.array(ref["theta_mean"]), np.array(ref["theta_sd"])
    warm_solves = nuts.counts["forward_solves"] - int((nuts.n_leapfrog + 1).sum())
    o["nuts_uv_solves_to_10pc"] = solves_to_accuracy_nuts(nuts, rm, rs, warm_solves)
    o["nuts_uv_warmup_solves"] = warm_solves
    lo, hi = zip(*(support(q) for q in priors_for(two)))

    n_smc, recs = smc_solves_to_accuracy(model, params, data, two, fit2, list(lo), list(hi),
                                         rm, rs, max_iter=args.smc_max_iter)
    o["smc_solves_to_10pc"] = n_smc
    o["smc_iterations"] = len(recs)
    o["smc_solves_total"] = recs[-1]["solves"] if recs else 0
    o["smc_history"] = recs
    print("ridge accuracy", o["nuts_uv_solves_to_10pc"], n_smc, flush=True)
    return o


def _markdown(o):
    fmt = lambda d: (f"{d['ess']:.0f} | {d.get('draws', '')} | {d['sampling_s']:.1f} | "
                     f"{d['ess_per_s']:.3g} | {d['forward_solves']} | {d['failed_solves']} | "
                     f"{d['divergences']} | {d['mean_leapfrog']:.1f} | {d['rhat']:.3f}")
    ok = lambda c: "met" if c else "**not met**"
    head = ("| case | sampler | ESS (min bulk) | draws/chain | sampling s | ESS/s | forward "
            "solves | failed solves | divergences | mean leapfrog | r-hat max |")
    lines = [
        "# Posterior sampling on the 1D dilute cell (NUTS vs baselines)",
        "",
        f"`benchmarks/posterior_1d.py`, scene `{o['scene']}` (nu_mean 0.05, St 50), "
        f"{o['cells']} cells, synthetic data with {o['noise']:.0%} noise, float64, one CPU "
        "device; 2 chains each. The machine is shared with other agents' jobs (load average "
        f"{o['machine']['load_avg']} at the start, {tuple(o['load_avg_end'])} at the end), "
        "so absolute times are noise; the ratios are measured in the same run.",
        "",
        *machine_markdown(o["machine"]),
        "",
    ]
    if "gradient" in o:
        g, a = o["gradient"], o["accuracy"]
        r1 = o["one_nuts"]["ess_per_s"] / o["one_rwm"]["ess_per_s"]
        lines += [
            "## Gradient cost",
            "",
            f"- warm log-density value (one steady solve): {g['value_s'] * 1e3:.2f} ms "
            "(best of 7)",
            f"- value + implicit gradient: {g['value_and_grad_s'] * 1e3:.2f} ms",
            f"- gradient / solve = **{g['gradient_over_solve']:.2f}** (target <= 0.5: "
            f"{ok(g['gradient_over_solve'] <= 0.5)})",
            "",
            "## rdiss_scale alone: effective samples per second (sampling phase)",
            "",
            head,
            "|---|---|---|---|---|---|---|---|---|---|---|",
            f"| rdiss_scale | NUTS | {fmt(o['one_nuts'])} |",
            f"| rdiss_scale | RWM | {fmt(o['one_rwm'])} |",
            "",
            f"- NUTS / RWM in ESS per second: **{r1:.1f}x** for rdiss_scale alone.",
            "",
            "## Forward solves to a posterior within 10 % (rdiss_scale)",
            "",
            f"Reference: quadrature of the likelihood on 141 points, ln rdiss_scale mean "
            f"{a['ref_mean_ln_rdiss']:.5f}, sd {a['ref_sd_ln_rdiss']:.5f}. Criterion: "
            "|mean - ref| <= 0.1 sd_ref and |sd/sd_ref - 1| <= 0.1, from then on.",
            "",
            f"- NUTS (2 chains, warm-up 40 included, {a['nuts_warmup_solves']} solves of it): "
            f"**{a['nuts_solves']}** forward solves",
            f"- GrainLearning-style iterative SMC (64 members per iteration, "
            f"`benchmarks/smc_baseline.py`): **{a['smc_solves']}** forward solves "
            f"({len(a['smc_history'])} iterations run)",
            "",
        ]
    r = o["ridge"]
    rp = r["reparam"]
    nu = r["nuts_uv"]
    rows = [("NUTS", "(u, s)", nu), ("RWM", "(ln R, logit e)", r["rwm_theta"]),
            ("RWM", "(u, s)", r["rwm_uv"])]
    if "nuts_theta" in r:
        rows.append(("NUTS", "(ln R, logit e)", r["nuts_theta"]))
    ratio = lambda d: nu["ess_per_s"] / d["ess_per_s"] if d["ess_per_s"] > 0 else float("inf")
    ref = r["reference"]
    lines += [
        "## The (rdiss_scale, e) ridge: effective samples per second (sampling phase)",
        "",
        f"Least-squares fit that starts the chains: rdiss_scale = {r['fit']['values'][0]:.3g}, "
        f"e = {r['fit']['values'][1]:.4f} (converged: {r['fit']['converged']}; "
        f"{r['fit']['message']}). Dissipation coordinates (`inference/reparam.py`, "
        f"q = {rp['q']}): a = {rp['a']:.4g}, b = {rp['b']:.4g} from the Gauss-Newton matrix at "
        "that point; u = ln(a R + b q), s = the position of v = ln(aR/(bq)) between the walls "
        "R = 0.01 and e = 0.999 of the default prior. NUTS in (u, s) ran "
        f"{nu['draws']} draws per chain after {o.get('ridge_warmup', 200)} warm-up steps "
        "(diagonal metric); every other sampler got the **same sampling wall time** "
        f"({r['budget_s']:.0f} s, `max_sampling_s`), RWM after 600 warm-up steps, NUTS in "
        "(ln R, logit e) after 150 (dense metric, as in the previous run).",
        "",
        head.replace("| case | sampler |", "| sampler | coordinates |"),
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *[f"| {a} | {c} | {fmt(d)} |" for a, c, d in rows],
        "",
        f"- NUTS (u, s) / RWM (ln R, logit e) in ESS per second: "
        f"**{ratio(r['rwm_theta']):.1f}x** (target >= 10x: "
        f"{ok(ratio(r['rwm_theta']) >= 10)}); NUTS (u, s) / RWM (u, s): "
        f"**{ratio(r['rwm_uv']):.1f}x** (the same coordinates for both: the fair comparison "
        "of the samplers); see the notes on r-hat before reading a ratio.",
        f"- per-parameter bulk ESS and r-hat: "
        + "; ".join(f"{a} {c}: ESS {', '.join(f'{k} {v:.0f}' for k, v in d['ess_each'].items())}"
                    f", r-hat {', '.join(f'{k} {v:.3f}' for k, v in d['rhat_each'].items())}"
                    for a, c, d in rows) + ".",
        "",
        "## The ridge posterior against quadrature",
        "",
        f"Reference: quadrature of the density in (u, s) on a {ref['points']}-point grid "
        f"(u within +-8 Laplace sd = {ref['sd_u']:.4f}, s in [-14, 14]; weight on the grid's "
        f"edge {ref['weight_on_grid_edge']:.1e}; {ref['failed']} failed solves; "
        f"{ref['seconds']:.0f} s).",
        "",
        "| | ln R mean | ln R sd | logit e mean | logit e sd | R mean | R sd | e mean | e sd |",
        "|---|---|---|---|---|---|---|---|---|",
        f"| quadrature | {ref['theta_mean'][0]:.4f} | {ref['theta_sd'][0]:.4f} | "
        f"{ref['theta_mean'][1]:.4f} | {ref['theta_sd'][1]:.4f} | {ref['value_mean'][0]:.4f} | "
        f"{ref['value_sd'][0]:.4f} | {ref['value_mean'][1]:.4f} | {ref['value_sd'][1]:.4f} |",
        *[f"| {a} {c} | {d['theta_mean'][0]:.4f} | {d['theta_sd'][0]:.4f} | "
          f"{d['theta_mean'][1]:.4f} | {d['theta_sd'][1]:.4f} | {d['mean']['rdiss_scale']:.4f} | "
          f"{d['sd']['rdiss_scale']:.4f} | {d['mean']['e']:.4f} | {d['sd']['e']:.4f} |"
          for a, c, d in rows],
        "",
        "## Forward solves to a ridge posterior within 10 %",
        "",
        "Criterion: mean and sd of both ln R and logit e within 10 % (of the reference sd) of "
        "the quadrature, from then on.",
        "",
        f"- NUTS in (u, s) (2 chains, warm-up included, {r['nuts_uv_warmup_solves']} solves of "
        f"it): **{r['nuts_uv_solves_to_10pc']}** forward solves",
        f"- GrainLearning-style iterative SMC (64 members per iteration, in (ln R, logit e), "
        f"first ensemble uniform in the prior box): **{r['smc_solves_to_10pc']}** forward "
        f"solves ({r['smc_iterations']} iterations, {r['smc_solves_total']} solves run; None: "
        "not reached)",
        "",
        f"Total benchmark time {o['total_s']:.0f} s.",
    ]
    return "\n".join(lines) + "\n"

if __name__ == "__main__":
    main()
