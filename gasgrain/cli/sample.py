"""``gasgrain sample``: the posterior of cell parameters given a measured profile (NUTS).

``gasgrain sample SCENE MEASURED.csv --param NAME [...] [--prior NAME=DIST(a,b)] [--chains N]
[--draws N] [--warmup N] [--seed S] [--allow-packing]`` draws from the posterior with the
No-U-Turn sampler (:mod:`inference.posterior`; blackjax), showing a progress bar on stderr
(warm-up and sampling: chains, draws, divergent transitions so far, time left), and writes,
only when the run succeeds,

- ``posterior.json``: per parameter ``mean``, ``sd``, ``q05``/``q50``/``q95``, ``rhat``,
  ``ess_bulk``/``ess_tail``, the prior and the least-squares value and stderr; the number of
  ``divergences``, ``failed_solves`` (proposals whose steady solve failed, rejected with log
  density -inf) and ``outside_support``; ``forward_solves``, ``wall_time_s``,
  ``ess_per_second`` (the smallest bulk ESS per second of sampling) and the Laplace
  approximation; ``diagnostics``: the convergence thresholds (split r-hat <= 1.01, bulk and
  tail ESS >= 100 per chain, no divergent transition), the flags of each parameter and the
  warnings; ``validity``: the validity block of the state the chains start from and, per
  criterion, the share of the draws whose state violates it (``draws``, on the draws the
  predictive band solves), and ``geometry_notes``; ``arviz``: whether ``posterior.nc`` was
  written;
- ``draws.csv``: one row per draw and chain (values and unconstrained coordinates);
- ``corner.png``: marginals and pairs in the unconstrained coordinates with the Laplace
  (Gauss-Newton) ellipse; ``trace.png``: per parameter the trace of every chain and its
  marginal; ``predictive.png`` and ``predictive.csv``: the posterior-predictive band of
  sqrt(T)/dU over the data;
- ``posterior.nc``: the draws as an ArviZ ``InferenceData`` (NetCDF), when the optional extra
  is installed (``pip install 'gasgrain[arviz]'``).

Every input (scene, names, priors, the CSV, every option) is checked before anything is
built or compiled: a bad one exits 2 with one line. A least-squares state at the packing
limit (the state the chains would start from) exits 3 with ``failure.json`` unless
``--allow-packing``. Each convergence check that fails prints one warning line with advice.

Priors (default: flat in the unconstrained coordinate within stated physical bounds) are
described in :mod:`inference.priors`. ``--reparam`` chooses the coordinates the chains move
in (:mod:`inference.reparam`; the posterior is the same): ``auto`` (default) samples the
dissipation coordinates u = ln(a R + b q), v = ln(a R / (b q)) (q = 1 - e, or 1 - e^2 for the
Lun dissipation; a, b from the Gauss-Newton matrix at the least-squares point) whenever
``rdiss_scale`` and ``e`` are both sampled and the data's best-determined direction is a sum
of the two rates, else the fit's coordinates; ``none`` and ``dissipation`` force one.

Any cell scene runs, 1D or 2D: in 2D the measured quantity is the depth-averaged profile
(rows ``r_over_d, sqrtT_over_dU, sigma``; point values with ``z_over_d`` are refused with
exit 2), each log-density evaluation is one warm-started 2D Newton-Krylov solve and its
gradient the implicit one at the 2D root.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._common import NotConvergedError, OutputStage, UserError, default_out, parse_float


__all__ = ["add_parser", "run_sample", "SAMPLE_OUTPUTS"]

#: every file ``gasgrain sample`` may write (an earlier run's that this one did not rewrite are
#: removed, so the folder describes one run)
SAMPLE_OUTPUTS = ("posterior.json", "draws.csv", "predictive.csv", "corner.png", "trace.png",
                  "predictive.png", "posterior.nc", "failure.json")


def add_parser(subparsers) -> None:
    s = subparsers.add_parser(
        "sample", help="posterior of parameters given a measured sqrt(T) profile (NUTS)",
        description="Bayesian posterior of the chosen parameters by the No-U-Turn sampler "
                    "(blackjax), one warm-started steady solve with an implicit gradient per "
                    "log-density evaluation. MEASURED.csv has columns r_over_d, sqrtT_over_dU, "
                    "sigma. Writes posterior.json, draws.csv, corner.png, trace.png, "
                    "predictive.png, predictive.csv and, with the arviz extra, posterior.nc.")
    s.add_argument("scene", metavar="SCENE",
                   help="a built-in scene name (see `gasgrain scenes`) or a TOML file")
    s.add_argument("measured", metavar="MEASURED.csv", help="the measured profile (CSV)")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable)")
    from .inference import _param_help

    s.add_argument("--param", dest="params", action="append", default=[], metavar="NAME",
                   help=_param_help().replace("a parameter", "a sampled parameter"))
    s.add_argument("--prior", dest="priors", action="append", default=[],
                   metavar="NAME=DIST(a,b)",
                   help="prior of one parameter: lognormal(m,s) (ln v ~ N(m,s^2)), normal(m,s), "
                        "uniform(a,b) (flat in the value) or flat(lo,hi) (flat in the "
                        "unconstrained coordinate); default flat in the unconstrained "
                        "coordinate within stated physical bounds (repeatable)")
    s.add_argument("--chains", type=int, default=4, metavar="N",
                   help="number of chains (a multiple of the device count; default %(default)s)")
    s.add_argument("--draws", type=int, default=1000, metavar="N",
                   help="draws per chain after warm-up (default %(default)s)")
    s.add_argument("--warmup", type=int, default=500, metavar="N",
                   help="warm-up (adaptation) steps per chain (default %(default)s)")
    s.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (>= 0)")
    s.add_argument("--max-tree-depth", type=int, default=8, metavar="D",
                   help="NUTS tree depth limit: at most 2^D leapfrog steps (default "
                        "%(default)s)")
    s.add_argument("--target-accept", type=parse_float, default=0.8, metavar="A",
                   help="step-size adaptation target (default %(default)s)")
    s.add_argument("--reparam", default="auto", choices=("auto", "none", "dissipation"),
                   help="sampling coordinates (the posterior is the same): auto (default) = "
                        "dissipation when rdiss_scale and e are both sampled and the data fit "
                        "it: u = ln(a R + b q) (total dissipation) and s, the position of "
                        "ln(a R / (b q)) (gas over collisional) between the prior's walls, "
                        "q = 1 - e; none = the fit's coordinates")
    s.add_argument("--predictive-draws", type=int, default=200, metavar="N",
                   help="draws solved for the predictive band (default %(default)s)")
    s.add_argument("--allow-packing", action="store_true",
                   help="sample even when the least-squares state that starts the chains "
                        "reaches the packing limit (otherwise: exit 3, failure.json with the "
                        "validity block)")
    s.add_argument("--out", default=default_out("sample"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    s.set_defaults(func=run_sample)


def _check_int(name, value, lo, hi):
    if not lo <= value <= hi:
        raise UserError(f"{name}={value} is outside the allowed range [{lo}, {hi}]")


def _check_inputs(args):
    """Every input checked, nothing built or compiled: ``(scene, names, priors, data)``."""
    from inference.measured import check_against_scene, read_profile_csv
    from inference.priors import priors_for

    from .inference import check_names, load_cell_scene

    scene = load_cell_scene(args.scene, args.overrides)
    names = check_names(args.params, scene)
    if args.reparam == "dissipation" and not {"rdiss_scale", "e"} <= set(names):
        raise UserError("--reparam dissipation: needs both --param rdiss_scale and --param e")
    try:
        priors = priors_for(names, args.priors)
    except ValueError as exc:
        raise UserError(f"--prior: {exc}") from None
    _check_int("--chains", args.chains, 1, 1024)
    _check_int("--draws", args.draws, 10, 10**6)
    _check_int("--warmup", args.warmup, 0, 10**6)
    _check_int("--seed", args.seed, 0, 2**31 - 1)
    _check_int("--max-tree-depth", args.max_tree_depth, 1, 12)
    _check_int("--predictive-draws", args.predictive_draws, 1, 10**5)
    if not (math.isfinite(args.target_accept) and 0.0 < args.target_accept < 1.0):
        raise UserError(f"--target-accept={args.target_accept} must be in (0, 1)")
    try:
        data = read_profile_csv(args.measured)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        check_against_scene(data, scene, source=str(args.measured))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if data.z_over_d is not None:
        raise UserError(f"{args.measured}: column z_over_d (point values in depth): gasgrain "
                        "sample observes the depth-averaged profile; give rows r_over_d, "
                        "sqrtT_over_dU, sigma only")
    if len(data) <= len(names):
        raise UserError(f"{args.measured}: {len(data)} rows cannot determine {len(names)} "
                        "parameters (need more rows than parameters)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    import jax

    nd = len(jax.devices())
    if args.chains % nd:
        raise UserError(f"--chains={args.chains} must be a multiple of the {nd} devices")
    return scene, names, priors, data


def _draws_lines(dv: dict) -> list[str]:
    """One warning per criterion that some of the evaluated draws violate."""
    n = dv["draws_evaluated"]
    lines = []
    for name, share in dv["share_violated"].items():
        if share:
            extra = (" (sampled with --allow-packing: those draws are not predictions)"
                     if name == "packing" else "")
            lines.append(f"validity: {100 * share:.3g} % of the posterior's draws "
                         f"({round(share * n)} of the {n} evaluated) violate {name}{extra}; "
                         "posterior.json validity.draws gives each share")
    return lines


def run_sample(args) -> int:
    scene, names, priors, data = _check_inputs(args)
    out = Path(args.out)

    import jax

    from inference import posterior
    from inference.fit import fit_profile
    from inference.posterior_plots import corner_plot, predictive_plot, trace_plot

    from ._common import write_csv
    from ._run import WarningLog, provenance
    from ._common import remove_stale
    from ._validity import geometry_notes, log_block, packs, refuse
    from .inference import cell_model

    model, params = cell_model(scene)
    nd = len(jax.devices())
    wlog = WarningLog()
    allow = bool(getattr(args, "allow_packing", False))
    fit = fit_profile(model, params, data, names)
    if fit.Y is None or not np.all(np.isfinite(fit.Y)) or not np.isfinite(fit.chi2):
        raise NotConvergedError(f"{scene.name}: the steady solve failed at the initial guess "
                                f"of the least-squares fit that starts the chains "
                                f"({fit.message}); nothing written")
    block0 = posterior.start_validity(scene, model, params, fit, names).block
    if packs(block0) and not allow:
        log_block(wlog, block0, False)
        wlog.flush()
        refuse(scene, block0, "the least-squares state that starts the chains",
                dict(command="sample", scene=scene.name, params=list(names),
                     fit_values=np.asarray(fit.values, float).tolist(),
                     fit_converged=bool(fit.converged)), out, SAMPLE_OUTPUTS)
    log_block(wlog, block0, allow)
    if not fit.converged:  # e.g. a ridge: the chains still start at its last point
        wlog.warn(f"the least-squares fit that starts the chains stopped before converging "
                  f"({fit.message}); the Laplace approximation is taken at its last point")
    try:
        res = posterior.sample(model, params, data, names, priors=priors, chains=args.chains,
                               draws=args.draws, warmup=args.warmup, seed=args.seed,
                               max_doublings=args.max_tree_depth,
                               target_accept=args.target_accept, fit=fit, progress=True,
                               reparam=args.reparam)
    except ValueError as exc:  # --reparam dissipation where the data do not fit it
        raise UserError(f"--reparam {args.reparam}: {exc}") from None
    except RuntimeError as exc:
        raise NotConvergedError(f"{scene.name}: {exc}; nothing written") from None
    band = posterior.predictive(res, model, params, data, n=args.predictive_draws,
                                seed=args.seed)
    dv = posterior.draws_validity(scene, model, params, res, band)
    doc = res.summary()
    import blackjax

    depth = "depth-averaged " if model.nz else ""
    notes = list(dict.fromkeys(geometry_notes(block0) + dv["geometry_notes"]))
    doc.update(scene=scene.name, measured=str(args.measured), simulated_data=data.simulated,
               quantity=f"{depth}sqrt(T)/dU",
               fit_converged=bool(fit.converged), fit_message=fit.message,
               sampler=f"blackjax {blackjax.__version__} NUTS (multinomial, windowed "
                       "adaptation)", cells=model.grid.n, cells_z=int(model.nz),
               dimensions=int(model.dimensions), devices=nd,
               processes=jax.process_count(),
               predictive=dict(draws_solved=band["n_draws"], failed_solves=band["failed"]),
               validity=dict(start=block0, at_packing_limit=packs(block0),
                             allow_packing=allow, draws=dv),
               geometry_notes=notes)
    for line in doc["diagnostics"]["warnings"]:
        wlog.warn(line)
    for line in _draws_lines(dv):
        wlog.warn(line)
    if jax.process_index() != 0:  # multi-process: one writer
        return 0
    cols, rows = res.draws_table()
    title = f"{scene.name}: {res.chains} chains x {res.draws} draws"
    units = {c: "1" for c in cols}
    with OutputStage(out) as st:
        doc["arviz"] = dict(written=False, engine=None, note=posterior.ARVIZ_MISSING)
        if posterior.arviz_available():
            prov = provenance()
            doc["arviz"] = posterior.write_netcdf(
                res, st.path("posterior.nc"), data, band,
                attrs=dict(scene=scene.name, quantity=f"{depth}sqrt(T)/dU",
                           created_by="gasgrain sample",
                           gasgrain_version=prov["gasgrain_version"],
                           jax_version=prov["jax_version"] or "",
                           command_line=" ".join(prov["command_line"]), date=prov["date"]))
        st.write_json("posterior.json", doc)
        write_csv(st, "draws.csv", [(c, rows[:, k]) for k, c in enumerate(cols)], units=units,
                  comments=[f"{scene.name}: posterior draws, {res.chains} chains x "
                            f"{res.draws} draws after {res.warmup} warm-up steps",
                            "theta_<name>: the unconstrained coordinate (logit, ln or the "
                            "value); logdensity: log posterior density up to a constant"])
        pred = [("r_over_d", data.r_over_d), ("sqrtT_over_dU", data.sqrtT_over_dU),
                ("sigma", data.sigma), ("model_q05", band["data_model_q05"]),
                ("model_q50", band["data_model_q50"]), ("model_q95", band["data_model_q95"]),
                ("predictive_q05", band["data_pred_q05"]),
                ("predictive_q95", band["data_pred_q95"])]
        write_csv(st, "predictive.csv", pred, units={c: "d" if c == "r_over_d" else "dU"
                                                     for c, _ in pred},
                  comments=[f"{scene.name}: posterior-predictive band of the {depth}"
                            f"sqrt(T)/dU profile at the data positions ({band['n_draws']} "
                            "draws solved)",
                            f"quantity: {depth}sqrt(T)/dU"])
        corner_plot(res, st.path("corner.png"), title=title)
        trace_plot(res, st.path("trace.png"), title=title)
        predictive_plot(data, band, st.path("predictive.png"), title=title,
                        depth_averaged=bool(model.nz))
    remove_stale(out, SAMPLE_OUTPUTS, st.names)
    fmt = lambda v, f: "n/a" if v is None else format(v, f)
    text = ", ".join(f"{n} = {v['mean']:.5g} ± {v['sd']:.2g} (r-hat {fmt(v['rhat'], '.3f')}, "
                     f"ESS {fmt(v['ess_bulk'], '.0f')})" for n, v in doc["params"].items())
    print(f"{scene.name}: {text}; {doc['divergences']} divergences, {doc['failed_solves']} "
          f"failed solves, {doc['forward_solves']} forward solves, "
          f"{doc['wall_time_s']:.1f} s; wrote {', '.join(st.names)} to {out}")
    wlog.flush()
    return 0
