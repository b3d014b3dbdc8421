"""``gasgrain riser``: the riser analysis of Gidaspow & Huilin (1998) (P2).

Subcommands:

* ``riser eos [--g0 cs|bagnold] [--data CSV] [--out DIR]``: weighted least-squares fit of the
  cohesive equation of state (P2 Eq. 22) with errors in ε, θ and P; writes ``eos.json``,
  ``fig13_temperature.png`` and ``fig14_eos.png`` (P2 Figs. 13/14 style).
* ``riser rdf POINTS.csv --width W --height H [--dr DR] [--temperature θ]``: edge-corrected g(r)
  of particle centres; writes ``rdf.csv``, ``summary.json`` and ``rdf.png``.
* ``riser temperature SAMPLES.csv``: θ from velocity samples (P2 Eqs. 1–2) with a bootstrap
  standard error; writes ``temperature.json``.

Every input is validated before any computation; user errors exit 2 with one line naming the
field or file, and nothing is written.
"""

from __future__ import annotations

import sys

import numpy as np

from ._common import OutputStage, UserError, check_range, default_out, parse_float, write_csv


def add_parser(subparsers):
    p = subparsers.add_parser(
        "riser", help="riser analysis of Gidaspow & Huilin (1998): EOS fit, g(r), temperature",
        description=__doc__.split("\n\n")[0],
    )
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])
    sub = p.add_subparsers(dest="riser_command", metavar="RISER_COMMAND")

    e = sub.add_parser("eos", help="fit P/(rho_s eps theta) = c0 + 2(1+e) eps g0 - (a eps + b eps^2)")
    e.add_argument("--g0", choices=("cs", "bagnold"), default="cs",
                   help="radial distribution at contact: Carnahan-Starling or Bagnold (default cs)")
    e.add_argument("--data", default=None, metavar="CSV",
                   help="CSV with columns eps, theta [m2/s2], P [Pa] (optional rel_eps, rel_theta, "
                        "rel_P); default: the 5 runs of P2 Tables 3+4 with all three measured")
    e.add_argument("--rho-s", type=parse_float, default=None,
                   help="material density, kg/m^3 (default 1768, implied by P2 Table 2)")
    e.add_argument("--e", type=parse_float, default=0.999, dest="restitution",
                   help="restitution coefficient e in (0, 1] (default 0.999, P2)")
    e.add_argument("--fix-intercept", action="store_true",
                   help="hold the dilute limit c0 at 1 (P2 Eq. 22) instead of fitting it")
    e.add_argument("--fit-e", action="store_true", help="also fit e (weakly identified)")
    e.add_argument("--method", choices=("odr", "effective_variance"), default="odr",
                   help="orthogonal-distance (default) or effective-variance weighted fit")
    e.add_argument("--out", default=default_out("riser-eos"), help="output folder")
    e.set_defaults(func=run_eos)

    r = sub.add_parser("rdf", help="radial distribution g(r) of particle centres in an image")
    r.add_argument("points", metavar="POINTS.csv", help="CSV with columns x, y (optional diameter)")
    r.add_argument("--width", type=parse_float, required=True, help="window width W (> 0), "
                   "same length unit as x")
    r.add_argument("--height", type=parse_float, required=True, help="window height H (> 0)")
    r.add_argument("--dr", type=parse_float, default=None,
                   help="bin width (default r_max/100)")
    r.add_argument("--r-max", type=parse_float, default=None,
                   help="largest separation (default a quarter of the shorter side)")
    r.add_argument("--temperature", type=parse_float, default=None, metavar="THETA",
                   help="granular temperature (> 0, m^2/s^2): adds W_over_theta and F to rdf.csv")
    r.add_argument("--method", choices=("translation", "inner"), default="translation",
                   help="edge correction: translation weights (default) or inner reference region")
    r.add_argument("--out", default=default_out("riser-rdf"), help="output folder")
    r.set_defaults(func=run_rdf)

    t = sub.add_parser("temperature", help="granular temperature from velocity samples")
    t.add_argument("samples", metavar="SAMPLES.csv",
                   help="CSV with columns v_theta, v_z (optional v_r), m/s (or [cm/s] in header)")
    t.add_argument("--bootstrap", type=int, default=1000,
                   help="bootstrap resamples for the standard error (0 to 1e6, default 1000)")
    t.add_argument("--seed", type=int, default=0, help="bootstrap seed (>= 0, default 0)")
    t.add_argument("--out", default=default_out("riser-temperature"), help="output folder")
    t.set_defaults(func=run_temperature)


# ---- eos ------------------------------------------------------------------------------------

def _load_eos_data(args, rho_s):
    from gasgrain.riser import data as rdata
    from inference.riser_eos import EOSData

    if args.data is None:
        ds = rdata.eos_dataset(rho_s=rho_s)
        source = ("P2 Tables 3+4: runs with eps, theta and P all measured (Table 3 rows "
                  f"{ds['row3'].tolist()}, Table 4 runs {ds['no4'].tolist()})")
        return EOSData.from_arrays(ds["eps"], ds["theta"], ds["P"]), source
    from gasgrain.csvio import read_columns

    try:
        cols, units = read_columns(args.data, ("eps", "theta", "P"),
                                   ("rel_eps", "rel_theta", "rel_P"), min_rows=1)
        _check_units(args.data, units, EOS_UNITS)
        kw = {k: cols[k] for k in ("rel_eps", "rel_theta", "rel_P") if k in cols}
        data = EOSData.from_arrays(cols["eps"], cols["theta"], cols["P"], **kw)
    except ValueError as exc:
        text = str(exc)
        where = "" if text.startswith(str(args.data)) else f"{args.data}: "
        raise UserError(f"--data {where}{text}") from None
    with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
        y = data.P / (rho_s * data.eps * data.theta)
    bad = ~((y >= COMPRESSIBILITY_RANGE[0]) & (y <= COMPRESSIBILITY_RANGE[1]))
    if bad.any():
        i = int(np.argmax(bad))
        raise UserError(f"--data {args.data}: row {i + 1}: P/(rho_s eps theta) = {y[i]:.3g} is "
                        f"outside [{COMPRESSIBILITY_RANGE[0]:g}, {COMPRESSIBILITY_RANGE[1]:g}] "
                        "(check the units: theta in m2/s2, P in Pa, --rho-s in kg/m3)")
    return data, str(args.data)


#: Units a ``--data`` header may state for each column (``theta [m2/s2]``); no unit means these.
EOS_UNITS = {"eps": ("", "-", "1"), "theta": ("", "m2/s2", "m^2/s^2"), "P": ("", "Pa"),
             "rel_eps": ("", "-", "1"), "rel_theta": ("", "-", "1"), "rel_P": ("", "-", "1")}


def _check_units(path, units, allowed) -> None:
    """Reject a header unit that is not the one the column is read in (it is never dropped)."""
    for col, unit in units.items():
        ok = allowed.get(col, ("",))
        if unit not in ok:
            want = " or ".join(f"[{u}]" for u in ok if u) or "no unit"
            raise ValueError(f"{path}: column {col} has unit [{unit}]; it is read in {want}")


#: Allowed P/(rho_s eps theta) of a data point: of order 1 for a granular gas (hard spheres
#: reach about 30 at eps = 0.6); outside this range the units are off, and the fit's
#: residuals would overflow.
COMPRESSIBILITY_RANGE = (1e-6, 1e6)


def run_eos(args):
    from .. import enable_float64

    enable_float64()
    from gasgrain.riser.data import RHO_S_DEFAULT

    rho_s = RHO_S_DEFAULT if args.rho_s is None else args.rho_s
    check_range("--rho-s", rho_s, 0.0, 1e5, lo_open=True)
    check_range("--e", args.restitution, 0.0, 1.0, lo_open=True)
    data, source = _load_eos_data(args, rho_s)
    free = ("a", "b") if args.fix_intercept else ("intercept", "a", "b")
    if args.fit_e:
        free = free + ("e",)
    if data.eps.size < len(free):
        raise UserError(f"--data: {data.eps.size} points cannot determine {len(free)} parameters")

    from inference.riser_eos import chi2_at, fit_eos

    fixed = {"rho_s": rho_s, "e": args.restitution}
    fit = fit_eos(data, g0=args.g0, free=free, fixed=fixed, method=args.method)
    chi2_p2 = chi2_at(data, fixed, g0=args.g0)
    v = fit.values
    result = {
        "model": "P/(rho_s eps theta) = c0 + 2(1+e) eps g0(eps) - (a eps + b eps^2)  (P2 Eq. 22)",
        "data_source": source,
        "n_points": fit.n_points,
        "g0": args.g0,
        "rho_s": v["rho_s"],
        "e": v["e"],
        "method": args.method,
        "free": list(fit.free),
        "coefficients": {n: {"value": v[n], "stderr": fit.stderr[n]} for n in ("a", "b")},
        "intercept": {"value": v["intercept"], "stderr": fit.stderr["intercept"]},
        "dilute_limit": fit.dilute_limit,
        "cohesive_share_025": fit.cohesive_share_025,
        "chi2": fit.chi2,
        "dof": fit.dof,
        "chi2_per_dof": fit.chi2_per_dof,
        "covariance": {"names": list(fit.free), "matrix": np.asarray(fit.covariance).tolist()},
        "converged": fit.converged,
        "relative_errors": {"eps": data.rel_eps.tolist(), "theta": data.rel_theta.tolist(),
                            "P": data.rel_P.tolist()},
        "p2_published": {"a": 0.73, "b": 8.957, "dilute_limit": 1.0,
                         "cohesive_share_025": 0.73 * 0.25 + 8.957 * 0.0625,
                         "chi2_per_point_on_these_data": chi2_p2 / fit.n_points},
    }
    result["hard_sphere_comparison"] = _hard_sphere_comparison(data, fit, args, fixed)
    if args.data is None:
        t3 = rdata_table3()
        result["table3_rows_P_s_repeats_W_s"] = t3["row"][t3["P_s_repeats_W_s"]].astype(
            int).tolist()
    if data.eps.max() < 0.15:
        result["warning"] = (f"data reach only eps = {data.eps.max():.3g}: the cohesive share at "
                             "0.25 is an extrapolation (see its stderr)")
    with OutputStage(args.out) as st:
        st.write_json("eos.json", result)
        _plot_eos(st, data, fit, args.g0, rho_s)
    hs = result["hard_sphere_comparison"]
    verdict = ("preferred over" if hs["can_distinguish"] else "not distinguished from")
    print(f"a = {v['a']:.4g} ± {fit.stderr['a']:.2g}, b = {v['b']:.4g} ± {fit.stderr['b']:.2g}, "
          f"dilute limit = {fit.dilute_limit['value']:.3f} ± {fit.dilute_limit['stderr']:.2g}, "
          f"cohesive share(0.25) = {fit.cohesive_share_025['value']:.3f} ± "
          f"{fit.cohesive_share_025['stderr']:.2g}, chi2/dof = {fit.chi2_per_dof:.3g}; "
          f"Eq. 22 {verdict} hard spheres (a = b = 0) (delta chi2 = {hs['delta_chi2']:.3g}, "
          f"95 % threshold {DCHI2_95_2DOF}); wrote {', '.join(st.names)} to {args.out}")
    if "warning" in result:
        print(f"gasgrain: warning: {result['warning']}", file=sys.stderr)
    return 0


def rdata_table3():
    from gasgrain.riser import data as rdata

    return rdata.load_table3()


#: Δχ² above which two nested models differing by 2 parameters are told apart at 95 %
#: (the 0.95 quantile of χ² with 2 degrees of freedom, -2 ln 0.05).
DCHI2_95_2DOF = 5.991


def _hard_sphere_comparison(data, fit, args, fixed):
    """P2 Eq. 22 against hard spheres (a = b = 0, P2 Eq. 4) on the same points.

    Both are fitted with the same method and the same free parameters except a, b, so
    Δχ² = χ²(hard spheres) − χ²(Eq. 22) is the likelihood-ratio statistic of the cohesive
    terms, χ² with 2 degrees of freedom under hard spheres: p = exp(−Δχ²/2). With no other
    parameter free the hard-sphere χ² has nothing to fit, and both are evaluated by the
    effective variance at fixed parameters (:func:`inference.riser_eos.chi2_at`).
    """
    from inference.riser_eos import chi2_at, fit_eos

    free = tuple(n for n in fit.free if n not in ("a", "b"))
    if free:
        hs = fit_eos(data, g0=args.g0, free=free, fixed=fixed | {"a": 0.0, "b": 0.0},
                     method=args.method)
        chi2_hs, chi2_22, definition = hs.chi2, fit.chi2, f"{args.method} fit"
        hs_values = {n: hs.values[n] for n in free}
    else:
        base = {k: fit.values[k] for k in ("intercept", "e", "rho_s")}
        chi2_hs = chi2_at(data, base | {"a": 0.0, "b": 0.0}, g0=args.g0)
        chi2_22 = chi2_at(data, base | {"a": fit.values["a"], "b": fit.values["b"]},
                          g0=args.g0)
        definition, hs_values = "effective variance at fixed parameters", {}
    dchi2 = float(chi2_hs - chi2_22)
    p = float(np.exp(-0.5 * max(dchi2, 0.0)))
    top = float(data.eps.max())
    from gasgrain.riser.data import REL_ERRORS
    from gasgrain.riser.kinetic import A_P2, B_P2

    coh = A_P2 * top + B_P2 * top**2
    share = fit.cohesive_share_025
    reach = (f"; the points reach only eps = {top:.3g}, where P2's cohesive part a eps + b "
             f"eps^2 is {coh:.2g} against a {100 * REL_ERRORS['total']:.0f} % error on each "
             "point; the cohesive share at eps = 0.25 is "
             + (f"not determined ({share['value']:.2g} ± {share['stderr']:.2g})"
                if not abs(share["value"]) > 2.0 * share["stderr"] else
                f"{share['value']:.2g} ± {share['stderr']:.2g}, an extrapolation"))
    if dchi2 > DCHI2_95_2DOF:
        verdict = (f"the data prefer the cohesive terms of Eq. 22 over hard spheres at 95 % "
                   f"(delta chi2 = {dchi2:.3g} > {DCHI2_95_2DOF} for 2 parameters)")
    else:
        verdict = (f"the data cannot distinguish Eq. 22 from hard spheres (delta chi2 = "
                   f"{dchi2:.3g} < {DCHI2_95_2DOF}, the 95 % threshold for 2 parameters)")
    return {
        "model": "hard spheres: P/(rho_s eps theta) = c0 + 2(1+e) eps g0(eps)  (P2 Eq. 4; "
                 "Eq. 22 with a = b = 0)",
        "free": list(free), "values": hs_values, "chi2_definition": definition,
        "chi2_hard_spheres": float(chi2_hs), "chi2_eq22": float(chi2_22),
        "dof_hard_spheres": int(data.eps.size - len(free)), "dof_eq22": int(fit.dof),
        "delta_chi2": dchi2, "p_value": p,
        "can_distinguish": bool(dchi2 > DCHI2_95_2DOF),
        "statement": verdict + reach,
    }


def _fit_segments(fit, lo, hi, top):
    """The fitted curve as (kind, eps, y) pieces: ``"data"`` over the data range [lo, hi]
    (solid) and ``"extrapolation"`` beyond it on either side up to ``top`` (dashed), each
    extrapolation stopping before the first point where the fit reaches P <= 0."""
    pieces = []
    inner = np.linspace(lo, hi, 100)
    y_in = np.asarray(fit.predict(inner), dtype=float)
    pieces.append(("data", inner, np.where(y_in > 0, y_in, np.nan)))
    sides = ([np.linspace(lo, 1e-4, 100)] if lo > 1e-4 else []) + (
        [np.linspace(hi, top, 200)] if top > hi else [])
    for side in sides:
        y = np.asarray(fit.predict(side))
        keep = np.cumprod(y > 0).astype(bool)  # up to the first P <= 0, outward from the data
        if keep.sum() >= 2:
            pieces.append(("extrapolation", side[keep], y[keep]))
    return pieces


def _plot_eos(st, data, fit, g0, rho_s):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gasgrain.riser import data as rdata
    from gasgrain.riser import kinetic

    t3, t4 = rdata.load_table3(), rdata.load_table4()
    # Fig. 13: theta measured (Table 4) and from the Table 3 pressures through Eq. 4; the
    # legend sits outside the axes, so it covers no point
    fig, ax = plt.subplots(figsize=(8.2, 4))
    order = np.argsort(t3["eps_s"])
    suspect = t3["P_s_repeats_W_s"][order]
    for name, style in (("bagnold", "-o"), ("cs", "--s")):
        th = np.asarray(kinetic.temperature_from_pressure(t3["P_s"][order], t3["eps_s"][order],
                                                          g0=name, rho_s=rho_s))
        line, = ax.plot(t3["eps_s"][order][~suspect], th[~suspect], style, ms=3,
                        label=f"from P (Eq. 4, {name} g0)")
        ax.plot(t3["eps_s"][order][suspect], th[suspect], "x", color=line.get_color(), ms=6,
                label=f"Table 3 rows with P_s = W_s\nas printed (suspect), {name} g0")
    ax.errorbar(t4["eps_s"], t4["theta"], yerr=rdata.REL_ERRORS["theta"] * t4["theta"], fmt="k^",
                label="CCD camera (Table 4)")
    ax.set_xlabel("solid volume fraction ε (-)")
    ax.set_ylabel("granular temperature θ (m²/s²)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(st.path("fig13_temperature.png"), dpi=120, bbox_inches="tight")
    plt.close(fig)

    # Fig. 14: the equation of state; the fit is solid over the data, dashed where it is
    # extrapolated, and not drawn where it would give P <= 0
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    y = data.P / (rho_s * data.eps * data.theta)
    ax.errorbar(data.eps, y, yerr=y * np.sqrt(data.rel_P**2 + data.rel_theta**2 + data.rel_eps**2),
                xerr=data.eps * data.rel_eps, fmt="ko", label="data", zorder=3)
    top = max(0.3, float(data.eps.max()))
    grid = np.linspace(1e-4, top, 200)
    labelled = set()
    for kind, x, yf in _fit_segments(fit, float(data.eps.min()), float(data.eps.max()), top):
        label = None
        if kind not in labelled:
            label = "fit (data range)" if kind == "data" else "fit, extrapolated"
            labelled.add(kind)
        ax.plot(x, yf, "b-" if kind == "data" else "b-.", lw=1.6 if kind == "data" else 1.0,
                label=label)
    ax.plot(grid, np.asarray(kinetic.hard_sphere_compressibility(grid, e=fit.values["e"], g0=g0)),
            "g:", label="hard spheres (Eq. 4)")
    ax.plot(grid, np.asarray(kinetic.cohesive_compressibility_p2(grid, g0=g0)), "r--",
            label="P2 Eq. 22")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel("solid volume fraction ε (-)")
    ax.set_ylabel("compressibility P/(ρ_s ε θ) (-)")
    ax.set_ylim(0, 4)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(st.path("fig14_eos.png"), dpi=120)
    plt.close(fig)


# ---- rdf ------------------------------------------------------------------------------------

#: Share of each side of the window the points must span: less means the window and the
#: points are in different length units. The size bounds relative to the window
#: (aspect ratio, r_max, bins) are those of :mod:`gasgrain.riser.rdf`.
MIN_SPAN_SHARE = 0.1

#: Largest granular temperature accepted, m^2/s^2 (velocity fluctuations below light speed).
MAX_THETA = 299_792_458.0 ** 2


def _check_rdf_sizes(args):
    """Every size check of ``riser rdf`` before the file is read; returns r_max."""
    from gasgrain.riser.rdf import MAX_ASPECT, MAX_BINS, MIN_R_MAX_SHARE

    for name, val in (("--width", args.width), ("--height", args.height)):
        check_range(name, val, 0.0, float("inf"), lo_open=True, hi_open=True)
    short, long_ = sorted((args.width, args.height))
    if long_ / short > MAX_ASPECT:
        raise UserError(f"--width {args.width:g} and --height {args.height:g}: the window's "
                        f"aspect ratio {long_ / short:.3g} exceeds {MAX_ASPECT:g}")
    if args.r_max is not None:
        check_range("--r-max", args.r_max, MIN_R_MAX_SHARE * short, short, hi_open=True)
    r_max = 0.25 * short if args.r_max is None else args.r_max
    if args.method == "inner" and not r_max < 0.5 * short:
        raise UserError(f"--r-max={r_max} must be below half the shorter side ({0.5 * short}) "
                        "for --method inner")
    if args.dr is not None:
        check_range("--dr", args.dr, r_max / MAX_BINS, r_max)
    if args.temperature is not None:
        check_range("--temperature", args.temperature, 0.0, MAX_THETA, lo_open=True)
    return r_max


def _check_span(path, x, y, width, height):
    for name, v, side, opt in (("x", x, width, "--width"), ("y", y, height, "--height")):
        span = float(np.max(v) - np.min(v))
        if span < MIN_SPAN_SHARE * side:
            raise UserError(f"{path}: the points span {span:.4g} in {name}, "
                            f"{100 * span / side:.3g} % of {opt} {side:g} (at least "
                            f"{100 * MIN_SPAN_SHARE:g} %): give the window in the unit of x, y")


def run_rdf(args):
    from gasgrain.csvio import read_columns
    from gasgrain.riser import potential, rdf

    r_max = _check_rdf_sizes(args)
    try:
        cols, units = read_columns(args.points, ("x", "y"), ("diameter",), min_rows=1)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    lengths = {units[k] for k in units}
    if len(lengths) > 1:
        raise UserError(f"{args.points}: columns x, y (and diameter) must share one length "
                        f"unit, got {', '.join(f'{k} [{u}]' for k, u in units.items())}")
    length_unit = lengths.pop() if lengths else ""
    dr = r_max / 100 if args.dr is None else args.dr
    d_mean = None
    if "diameter" in cols:
        dia = cols["diameter"]
        if np.any(dia <= 0):
            raise UserError(f"{args.points}: column diameter must be > 0 in every row")
        d_mean = float(np.mean(dia))
        if 1.5 * d_mean > r_max:
            raise UserError(f"--r-max={r_max} must reach 1.5 x the mean diameter ({1.5 * d_mean}) "
                            "to find the contact peak")
        if dr > d_mean:
            raise UserError(f"--dr={dr:g} must be at most the mean diameter ({d_mean:g}) to "
                            "resolve the contact peak" + ("" if args.dr is not None else
                                                          " (the default is r_max/100)"))
    try:
        rdf.validate_points(cols["x"], cols["y"], args.width, args.height)
    except ValueError as exc:
        raise UserError(f"{args.points}: {exc}") from None
    _check_span(args.points, cols["x"], cols["y"], args.width, args.height)
    try:
        res = rdf.radial_distribution(cols["x"], cols["y"], args.width, args.height, dr=args.dr,
                                      r_max=r_max, method=args.method)
    except ValueError as exc:
        raise UserError(f"{args.points}: {exc}") from None

    info = potential.contact_and_barrier(res.r, res.g, d_mean, res.g_stderr)
    summary = {
        "n_particles": res.n_particles, "n_reference": res.n_reference, "method": res.method,
        "length_unit": length_unit or "the unit of x, y",
        "window": [res.width, res.height], "dr": float(res.edges[1] - res.edges[0]),
        "r_max": float(res.edges[-1]), "d_mean": d_mean,
    } | {k: (v if isinstance(v, bool) or np.isfinite(v) else None) for k, v in info.items()}
    warnings = []
    if not info["contact_peak_resolved"]:
        warnings.append(
            f"no contact peak resolved: the largest first-peak excess, g = {info['g_contact']:.3g}"
            f" at r = {info['r_contact']:.4g}, is only {info['peak_significance']:.2g} standard "
            f"errors above 1 (needs {potential.PEAK_SIGNIFICANCE:g}); r_contact, g_contact, r0 "
            "and the W values describe noise" + ("" if d_mean else
                                                 " (no diameter column to locate contact)"))
    summary["warnings"] = warnings
    length = length_unit or "length unit of x, y"
    columns = [("r", res.r), ("g", res.g)]
    units = {"r": length, "g": "-"}
    if args.temperature is not None:
        with np.errstate(divide="ignore"):
            w = np.where(res.g > 0, -np.log(np.where(res.g > 0, res.g, 1.0)), np.nan)
        columns += [("W_over_theta", w), ("F", potential.mean_force(res.r, res.g))]
        units |= {"W_over_theta": "-", "F": f"1/({length})"}
        summary["temperature"] = args.temperature
        summary["W_contact"] = (args.temperature * info["W_over_theta_contact"]
                                if np.isfinite(info["W_over_theta_contact"]) else None)
    comments = [f"radial distribution g(r) of {res.n_particles} particle centres, {res.method} "
                "edge correction; r is the bin centre"]
    if args.temperature is not None:
        comments.append("W_over_theta = -ln g (P2 Eq. 16), F = -d(W/theta)/dr (P2 Eq. 17); "
                        "empty where g = 0")
    with OutputStage(args.out) as st:
        write_csv(st, "rdf.csv", columns, units=units, comments=comments)
        st.write_json("summary.json", summary)
        _plot_rdf(st, res, [c for _, c in columns], args.temperature is not None, length)
    peak = ("resolved" if info["contact_peak_resolved"] else "not resolved")
    print(f"{res.n_particles} particles: contact peak g = {info['g_contact']:.4g} at r = "
          f"{info['r_contact']:.4g} ({peak}, {info['peak_significance']:.2g} standard errors); "
          f"wrote {', '.join(st.names)} to {args.out}")
    for w in warnings:
        print(f"gasgrain: warning: {w}", file=sys.stderr)
    return 0


def _plot_rdf(st, res, columns, with_force, length):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = 3 if with_force else 1
    fig, axes = plt.subplots(n, 1, figsize=(5, 2.6 * n), sharex=True, squeeze=False)
    axes[0, 0].plot(res.r, res.g, "k-")
    axes[0, 0].axhline(1.0, color="0.6", lw=0.8)
    axes[0, 0].set_ylabel("radial distribution g(r) (-)")
    if with_force:
        axes[1, 0].plot(res.r, columns[2], "b-")
        axes[1, 0].set_ylabel("W/θ = −ln g (-)")
        axes[2, 0].plot(res.r, columns[3], "r-")
        axes[2, 0].set_ylabel(f"F = −d(W/θ)/dr (1/{length})", fontsize=8)
    axes[-1, 0].set_xlabel(f"separation r ({length})")
    fig.tight_layout()
    fig.savefig(st.path("rdf.png"), dpi=120)
    plt.close(fig)


# ---- temperature ----------------------------------------------------------------------------

def run_temperature(args):
    from .. import enable_float64

    enable_float64()
    from gasgrain.riser import temperature as tmod

    check_range("--bootstrap", args.bootstrap, 0, 1_000_000)
    check_range("--seed", args.seed, 0, 2**63 - 1)
    try:
        s = tmod.read_velocity_samples(args.samples)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        est = tmod.granular_temperature(s["v_theta"], s["v_z"], s.get("v_r"),
                                        n_bootstrap=args.bootstrap, seed=args.seed)
    except ValueError as exc:
        raise UserError(f"{args.samples}: {exc}") from None
    out = est.to_dict() | {"units": {"mean": "m/s", "sigma": "m/s", "theta": "m2/s2",
                                     "theta_stderr": "m2/s2", "anisotropy": "-"},
                           "quantities": dict(tmod.QUANTITIES)}
    with OutputStage(args.out) as st:
        st.write_json("temperature.json", out)
    se = f" ± {est.theta_stderr:.2g}" if np.isfinite(est.theta_stderr) else ""
    print(f"theta = {est.theta:.4g}{se} m2/s2 (N = {est.n_samples}; "
          f"assumption: {est.assumption}); wrote temperature.json to {args.out}")
    return 0
