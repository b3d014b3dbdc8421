"""``gasgrain shear``: homogeneous simple shear of a gas–solid suspension (docs/physics.md §5.1).

Sweeps ν × St (several ``--nu`` or ``--stokes`` values; ``inf`` = dry), prints a table, the dry
limit and the limiting Stokes number St* (Φ_v = Γ_c) per ν, and writes ``DIR/shear.csv``
(columns ``nu,e,friction,rdiss_scale,stokes,T_over_dgamma2,viscous_over_collisional``),
``DIR/shear.png`` (T/(dγ̇)² against St, log axes, dry limits dashed, St* starred) and
``DIR/shear.json`` (the run record, e_eff, and per ν the dry limit and St*).
``--sensitivities`` also writes ``DIR/shear_sensitivities.csv`` (∂ ln T/∂p by implicit
differentiation).

All inputs are validated before anything is computed; user errors exit 2 with one line naming
the field and its allowed range; files are staged and renamed into place only on success.
"""

from __future__ import annotations

import math

import numpy as np

from ._common import NotConvergedError, OutputStage, UserError, check_range, default_out
from ._common import parse_float, write_csv


__all__ = ["add_parser", "run"]

DEFAULT_NU = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
DEFAULT_STOKES = tuple(float(s) for s in np.logspace(0.0, 4.0, 17)) + (math.inf,)
CSV_COLUMNS = ("nu", "e", "friction", "rdiss_scale", "stokes", "T_over_dgamma2",
               "viscous_over_collisional")

#: Largest finite shear Stokes number: beyond it Phi_v/Gamma_c < 1e-10 at every nu, the dry
#: limit to 10 digits (``inf`` is the dry limit itself).
MAX_FINITE_STOKES = 1e12

# Closure option names (KineticTheory keywords); the radial list follows the catalogue.
_RADIAL = ("carnahan_starling", "bagnold", "lun_savage", "ma_ahmadi", "torquato")
_TRANSPORT = ("jenkins_richman", "lun", "gidaspow")
_DISSIPATION = ("jenkins_richman", "lun")
_FRICTION = ("first_order", "second_order", "sliding_slaved", "exp_fit")


def add_parser(subparsers):
    p = subparsers.add_parser(
        "shear", help="homogeneous simple shear: steady T/(d gamma)^2 over a sweep of St",
        description="Steady granular temperature of homogeneous simple shear in a viscous gas: "
        "production = collisional + viscous dissipation (docs/physics.md §5.1). St = tau_s * "
        "gamma_dot with tau_s = rho_s d^2/(18 mu_g); 'inf' means dry.")
    p.add_argument("--nu", type=parse_float, nargs="+", action="extend", default=None,
                   metavar="X", help="solid volume fraction(s), 0 < nu < 0.6 (as flow.nu_mean); repeat the "
                   f"flag or list several values (default: {' '.join(map(str, DEFAULT_NU))})")
    p.add_argument("--e", type=parse_float, default=0.95, metavar="X",
                   help="normal restitution, 0 < e <= 1 (default: %(default)s)")
    p.add_argument("--friction", type=parse_float, default=0.0, metavar="X",
                   help="Coulomb friction mu_f >= 0, entering through e_eff (default: %(default)s)")
    p.add_argument("--friction-model", choices=_FRICTION, default="first_order",
                   help="effective restitution: first_order e - (pi/2) mu_f, or exp_fit "
                   "(default: %(default)s)")
    p.add_argument("--rdiss-scale", type=parse_float, default=1.0, metavar="X",
                   help="multiplier on Sangani's R_diss, > 0 (default: %(default)s)")
    p.add_argument("--eps-m", type=parse_float, default=0.01, metavar="X",
                   help="lubrication cut-off eps_m, 0 < eps_m < 1 (default: %(default)s)")
    p.add_argument("--stokes", type=parse_float, nargs="+", action="extend", default=None,
                   metavar="X",
                   help="shear Stokes number(s) St = tau_s * gamma_dot > 0 (not the Couette "
                   "cell's tau_s dU/W), or inf for dry (default: 17 values log-spaced over "
                   "[1, 1e4] plus inf)")
    p.add_argument("--g0", choices=_RADIAL, default="carnahan_starling",
                   help="radial distribution at contact (default: %(default)s)")
    p.add_argument("--transport", choices=_TRANSPORT, default="jenkins_richman",
                   help="shear viscosity closure (default: %(default)s)")
    p.add_argument("--dissipation", choices=_DISSIPATION, default="jenkins_richman",
                   help="collisional dissipation form (default: %(default)s)")
    p.add_argument("--sensitivities", action="store_true",
                   help="also write shear_sensitivities.csv (d ln T/d parameter)")
    p.add_argument("--out", default=default_out("shear"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    p.set_defaults(func=run)
    return p


def _check(label: str, scene_key: str, value) -> None:
    """The range rule of the scene key with the same meaning (one table of bounds)."""
    from ..scenes.couette.parameters import check_scene_value
    from ..scenes.spec import SceneError

    try:
        check_scene_value(label, scene_key, value)
    except SceneError as exc:
        raise UserError(str(exc)) from None


def _validate(args, kt):
    """Every check before any computation (plain floats: nothing is traced or compiled);
    returns (nus, stokes, e_eff)."""
    from gasgrain.closures.friction import E_EFF_FORMS
    from gasgrain.scenes.spec import NU_MEAN_MAX

    packing = float(kt.packing)
    if args.nu is None:
        args.nu = list(DEFAULT_NU)
    for nu in args.nu:
        check_range("--nu", nu, 0.0, min(packing, NU_MEAN_MAX), lo_open=True, hi_open=True)
    _check("--e", "material.e", args.e)
    _check("--friction", "material.mu_f", args.friction)
    e_eff = float(E_EFF_FORMS[args.friction_model](args.e, args.friction))
    if not 0.0 < e_eff <= 1.0:
        raise UserError(f"--friction={args.friction:g} with --e={args.e:g} and --friction-model "
                        f"{args.friction_model} gives the effective restitution e_eff="
                        f"{e_eff:.4g}; e_eff must lie in (0, 1] (docs/physics.md §3.4)")
    _check("--rdiss-scale", "gas.rdiss_scale", args.rdiss_scale)
    _check("--eps-m", "gas.eps_m", args.eps_m)
    stokes = list(DEFAULT_STOKES) if args.stokes is None else list(args.stokes)
    for st in stokes:
        _check("--stokes", "flow.stokes", st)  # the range of a Stokes number (tau_s gamma_dot)
        if math.isfinite(st) and st > MAX_FINITE_STOKES:
            raise UserError(f"--stokes={st:g}: a finite St above {MAX_FINITE_STOKES:g} is dry "
                            "to 10 digits (Phi_v/Gamma_c below 1e-10); give inf for the dry "
                            "limit")
    return np.asarray(args.nu, dtype=float), np.asarray(stokes, dtype=float), e_eff


def _fmt(x) -> str:
    x = float(x)
    return ("inf" if x > 0 else "-inf") if math.isinf(x) else f"{x:.10g}"


_ST_LABEL = "shear Stokes number St = τ_s γ̇ (-)"
_T_LABEL = "granular temperature T/(d γ̇)² (-)"


def _plot(path, nus, stokes, t, t_dry, st_star, t_star):
    """T/(d γ̇)² against St per ν, the dry limits dashed and St* (Φ_v = Γ_c) as a star on
    each curve whose St* lies inside the swept range; the legend lists what is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fin = np.isfinite(stokes)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if not fin.any():  # dry only: the dry limit against nu
        t_dry = np.where(np.isfinite(t_dry) & (t_dry > 0), t_dry, np.nan)
        ax.plot(nus, t_dry, marker="o")
        if np.isfinite(t_dry).any():
            ax.set_yscale("log")
        ax.set_xlabel("solid volume fraction ν (-)")
        ax.set_ylabel("dry granular temperature T/(d γ̇)² (-)")
        ax.set_title("Homogeneous simple shear, dry limit J/(15(1 - e_eff))", fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return
    lo, hi = stokes[fin].min(), stokes[fin].max()
    stars = 0
    dashed = False
    t = np.where(np.isfinite(t) & (t > 0), t, np.nan)  # log axes: only positive values
    for i, nu in enumerate(nus):
        (line,) = ax.plot(stokes[fin], t[i, fin], marker=".", label=f"ν = {nu:g}")
        if np.isfinite(t_dry[i]):
            ax.axhline(t_dry[i], color=line.get_color(), ls="--", lw=0.9)
            dashed = True
        if (np.isfinite(st_star[i]) and np.isfinite(t_star[i]) and t_star[i] > 0
                and lo <= st_star[i] <= hi):
            ax.plot([st_star[i]], [t_star[i]], marker="*", ms=13, ls="none",
                    color=line.get_color(), markeredgecolor="k", markeredgewidth=0.8, zorder=4)
            stars += 1
    handles, labels = ax.get_legend_handles_labels()
    if dashed:
        handles.append(Line2D([], [], color="0.3", ls="--", lw=0.9))
        labels.append("dry limit (St = inf)")
    if stars:
        handles.append(Line2D([], [], marker="*", ms=11, ls="none", color="0.6",
                              markeredgecolor="k", markeredgewidth=0.8))
        labels.append("St*: viscous = collisional dissipation")
    ax.set_xscale("log")
    ax.set_xlim(lo / 1.5, hi * 1.5)  # the swept St, whether or not any T could be drawn
    if np.isfinite(t).any() or dashed:
        ax.set_yscale("log")
    ax.set_xlabel(_ST_LABEL)
    ax.set_ylabel(_T_LABEL)
    ax.set_title("Homogeneous simple shear" + ("" if stars == len(nus) else
                 f" (St* outside the swept St for {len(nus) - stars} of {len(nus)} ν)"),
                 fontsize=9)
    ax.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
              borderaxespad=0.0)  # outside the axes: it covers no curve and no star
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def run(args) -> int:
    from .. import enable_float64

    enable_float64()
    from gasgrain.closures import KineticTheory  # heavy imports after argparse

    try:
        kt = KineticTheory(radial=args.g0, transport=args.transport,
                           dissipation=args.dissipation, friction=args.friction_model)
    except (ValueError, KeyError) as exc:
        raise UserError(f"closure choice not available: {exc}") from None
    nus, stokes, e_eff = _validate(args, kt)

    from gasgrain.scenes import shear as scene

    kw = dict(kt=kt, rdiss_scale=args.rdiss_scale, log_eps_m=math.log(args.eps_m))
    grid_nu, grid_st = np.meshgrid(nus, stokes, indexing="ij")
    sol = scene.simple_shear_temperature(grid_nu, args.e, args.friction, grid_st, **kw)
    t = np.asarray(sol.t_over_dgamma2)
    ratio = np.asarray(sol.viscous_over_collisional)
    ok = np.asarray(sol.converged)
    dry = scene.simple_shear_temperature(nus, args.e, args.friction, math.inf, **kw)
    st_star, t_star, ok_star = (np.asarray(a) for a in
                                scene.limiting_stokes(nus, args.e, args.friction, **kw))
    t_dry = np.asarray(dry.t_over_dgamma2)
    ok_dry = np.asarray(dry.converged)
    if e_eff >= 1.0:  # elastic and dry: no steady state, T grows without bound
        elastic_dry = np.isinf(grid_st)
        t, ratio, ok = np.where(elastic_dry, np.inf, t), np.where(elastic_dry, 0.0, ratio), \
            ok | elastic_dry
        t_dry, ok_dry = np.full_like(t_dry, np.inf), np.ones_like(ok_dry)
        st_star, ok_star = np.full_like(st_star, np.inf), np.ones_like(ok_star)
        t_star = np.full_like(t_star, np.nan)

    # a converged steady temperature is positive and finite (except elastic and dry, where
    # T grows without bound); anything else (an underflow at extreme inputs) counts as failed
    ok = ok & ((np.isfinite(t) & (t > 0)) | (np.isinf(t) & np.isinf(grid_st)))
    lines = [f"{'nu':>6} {'e':>5} {'friction':>8} {'rdiss':>6} {'St':>10} "
             f"{'T/(d g)^2':>12} {'Phi_v/Gam_c':>12}"]
    for i, nu in enumerate(nus):
        for j, st in enumerate(stokes):
            flag = "" if ok[i, j] else "  (not converged)"
            lines.append(f"{nu:6.3g} {args.e:5.3g} {args.friction:8.3g} {args.rdiss_scale:6.3g} "
                         f"{_fmt(st):>10.10} {t[i, j]:12.5g} {ratio[i, j]:12.4g}{flag}")
    lines.append("")
    lines.append(f"e_eff = {e_eff:.4f}; St = tau_s*gamma_dot, tau_s = rho_s d^2/(18 mu_g)")
    lines.append(f"{'nu':>6} {'dry T/(d g)^2':>14} {'St* (Phi_v=Gam_c)':>18}")
    for i, nu in enumerate(nus):
        lines.append(f"{nu:6.3g} {t_dry[i]:14.5g} {st_star[i]:18.5g}")
    if nus.max() > 0.45:
        lines.append("note: Sangani's R_diss fit is used above nu = 0.45 (k1 < 0 above 0.471).")
    if np.any(stokes < 1.0):
        lines.append("note: St < 1 lies outside the validity of the dissipation law (St >~ 1).")
    lines.append("note: isotropic theory; it diverges as nu -> 0 at finite St (Tsao & Koch 1995).")

    bad = int((~ok).sum() + (~ok_dry).sum() + (~ok_star).sum())
    n = grid_nu.size
    const = lambda v: np.full(n, float(v))  # noqa: E731
    columns = list(zip(CSV_COLUMNS, (grid_nu, const(args.e), const(args.friction),
                                     const(args.rdiss_scale), grid_st, t, ratio)))
    comments = [_CSV_COMMENT.format(e_eff=e_eff, model=args.friction_model, g0=args.g0)]
    with OutputStage(args.out) as stage:
        write_csv(stage, "shear.csv", columns, units=dict.fromkeys(CSV_COLUMNS, "-"),
                  comments=comments)
        _plot(stage.path("shear.png"), nus, stokes, t, t_dry, st_star, t_star)
        stage.write_json("shear.json", _summary(args, e_eff, nus, stokes, t_dry, st_star,
                                                t_star, bad))
        if args.sensitivities:
            _sensitivity_csv(stage, scene, grid_nu, grid_st, args, kw)
    print("\n".join(lines))
    print(f"wrote {', '.join(stage.names)} to {args.out}")
    if bad:
        raise NotConvergedError(f"{bad} simple-shear solve(s) did not converge (see table)")
    return 0


def _summary(args, e_eff, nus, stokes, t_dry, st_star, t_star, bad) -> dict:
    """``shear.json``: the inputs, e_eff, and per ν the dry limit and St* (``null`` where it
    does not exist: no steady state when e_eff = 1 and dry)."""
    def value(x):
        x = float(x)
        return x if math.isfinite(x) else None

    return {
        "quantity": "homogeneous simple shear: steady T/(d gamma_dot)^2 (dimensionless) per "
                    "nu and shear Stokes number St = tau_s gamma_dot (dimensionless; inf: dry)",
        "closures": {"g0": args.g0, "transport": args.transport,
                     "dissipation": args.dissipation, "friction_model": args.friction_model},
        "e": args.e, "friction": args.friction, "e_eff": e_eff,
        "rdiss_scale": args.rdiss_scale, "eps_m": args.eps_m,
        "stokes": [float(x) for x in stokes],
        "per_nu": [{"nu": float(nu), "dry_T_over_dgamma2": value(t_dry[i]),
                    "stokes_star": value(st_star[i]),
                    "T_over_dgamma2_at_stokes_star": value(t_star[i])}
                   for i, nu in enumerate(nus)],
        "stokes_star_definition": "St* where viscous dissipation Phi_v equals collisional "
                                  "dissipation Gamma_c",
        "not_converged": bad,
        "files": {"shear.csv": "T_over_dgamma2 per (nu, stokes)",
                  "shear.png": "T/(d gamma_dot)^2 against St, dry limits dashed, St* starred"},
    }


_CSV_COMMENT = ("homogeneous simple shear: steady granular temperature T/(d gamma_dot)^2 per "
                "solid fraction nu and shear Stokes number St = tau_s gamma_dot (inf: dry); "
                "e_eff = {e_eff:.6g} ({model}), g0 = {g0}; all columns dimensionless")


def _sensitivity_csv(stage, scene, grid_nu, grid_st, args, kw) -> None:
    s = scene.log_temperature_sensitivities(grid_nu, args.e, args.friction, grid_st, **kw)
    names = ["nu", "stokes", "dlnT_dnu", "dlnT_de", "dlnT_dfriction", "dlnT_drdiss_scale",
             "dlnT_dstokes", "dlnT_dlog_eps_m"] + [f"dlnT_dk1_{k}" for k in range(4)]
    cols = [grid_nu, grid_st, s.nu, s.e, s.mu_f, s.rdiss_scale, s.shear_stokes, s.log_eps_m] + \
        [s.k1_coeffs[..., k] for k in range(4)]
    write_csv(stage, "shear_sensitivities.csv",
              [(n, np.asarray(c)) for n, c in zip(names, cols)],
              units=dict.fromkeys(names, "-"),
              comments=["d ln T / d parameter of homogeneous simple shear (implicit "
                        "differentiation), per nu and shear Stokes number St (inf: dry)"])
