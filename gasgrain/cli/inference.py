"""``gasgrain sensitivity``, ``gasgrain fit`` and ``gasgrain synth``: inverse problems.

- ``gasgrain sensitivity SCENE --param NAME [--param ...] [--sweep KEY=START:STOP:N[:log]]
  [--check-fd]`` writes ``sensitivity.csv`` (one row per sweep value and radius: the sweep
  value, ``r_over_d``, ``sqrtT_over_dU`` and ``dlnsqrtT_dln_<name>`` per parameter),
  ``sensitivity.png`` (heat maps over r and the swept value) and ``summary.json`` (``params``,
  ``sweep``, ``converged``, and with ``--check-fd`` ``fd_max_rel_diff``).
- ``gasgrain fit SCENE MEASURED.csv --param NAME [...]`` fits by weighted least squares
  (:mod:`inference.fit`) and writes ``fit.json`` (``params.<name>.value``/``stderr``,
  ``correlation``, ``chi2_per_dof``, ``iterations``, ``converged``; with ``--profile NAME`` a
  profile-likelihood interval), ``fit.csv`` and ``fit.png`` (data, fit, residuals).
  MEASURED.csv: columns ``r_over_d, sqrtT_over_dU, sigma`` (:mod:`inference.measured`).
- ``gasgrain synth SCENE --noise REL --seed S --out FILE.csv`` writes a simulated measurement
  in that format (labelled ``# SIMULATED DATA``) and ``FILE.json`` with the truth.

Parameter names are those of the cell's parameter table
(:data:`gasgrain.scenes.couette.parameters.PARAMETERS`: ``rdiss_scale``, ``k1`` or
``k1_0..k1_3``, ``e``, ``e_w``, ``stokes``, ..., and in 2D the side-wall ``e_sw``, ``mu_sw``,
``beta0_sw``, ``side_speed``) or scene keys such as ``flow.stokes``. Every input is validated before any solve (exit 2, nothing
written); a fit or sweep that does not converge writes its files and exits 3.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from ._common import NotConvergedError, OutputStage, UserError, default_out, parse_float


__all__ = ["add_parser", "run_sensitivity", "run_fit", "run_synth", "load_cell",
           "check_names"]



def _scene_args(p) -> None:
    p.add_argument("scene", metavar="SCENE",
                   help="a built-in scene name (see `gasgrain scenes`) or a TOML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable)")


def _param_help() -> str:
    """The ``--param`` help, from the cell's parameter table."""
    from ..scenes.couette.parameters import PARAMETERS

    def one(p):
        if p.size > 1:
            return f"{p.name} (or {p.name}_0..{p.name}_{p.size - 1})"
        key = f"ln {p.scene_key}" if p.name.startswith("log_") else p.scene_key
        return f"{p.name} ({key}{', 2D' if p.dims == (2,) else ''})"

    names = ", ".join(one(p) for p in PARAMETERS)
    return f"a parameter (repeatable): {names}"


def _param_arg(p) -> None:
    p.add_argument("--param", dest="params", action="append", default=[], metavar="NAME",
                   help=_param_help())


def add_parser(subparsers) -> None:
    """Register ``sensitivity``, ``fit`` and ``synth``."""
    s = subparsers.add_parser(
        "sensitivity", help="normalised sensitivities dln(sqrtT)/dln(param) over a sweep",
        description="Implicit-gradient sensitivities of the sqrt(T) profile, batched over a "
                    "sweep of one parameter; writes sensitivity.csv, sensitivity.png, "
                    "summary.json.")
    _scene_args(s)
    _param_arg(s)
    s.add_argument("--sweep", metavar="KEY=START:STOP:N[:log]",
                   help="sweep a parameter (e.g. flow.stokes=10:1000:64:log); default: none")
    s.add_argument("--check-fd", action="store_true",
                   help="also central finite differences; report fd_max_rel_diff")
    s.add_argument("--chunk", type=int, default=8, metavar="N",
                   help="solves per batched call (rounded up to a multiple of the device "
                        "count; default %(default)s)")
    s.add_argument("--out", default=default_out("sensitivity"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    s.set_defaults(func=run_sensitivity)

    f = subparsers.add_parser(
        "fit", help="fit parameters to a measured sqrt(T) profile",
        description="Weighted least squares through the steady solve (Levenberg-Marquardt); "
                    "MEASURED.csv has columns r_over_d, sqrtT_over_dU, sigma. Writes fit.json, "
                    "fit.csv, fit.png.")
    _scene_args(f)
    f.add_argument("measured", metavar="MEASURED.csv", help="the measured profile (CSV)")
    _param_arg(f)
    f.add_argument("--init", action="append", default=[], metavar="NAME=VALUE",
                   help="initial value of a fitted parameter (default: the scene's value)")
    f.add_argument("--method", default="lm", choices=("lm", "optimistix", "adam", "lbfgs"),
                   help="optimiser (default %(default)s)")
    f.add_argument("--profile", metavar="NAME",
                   help="also a profile-likelihood interval for this fitted parameter")
    f.add_argument("--max-iter", type=int, default=None, metavar="N",
                   help="iteration limit (default: 100 for lm/optimistix)")
    f.add_argument("--scale-covariance", action="store_true",
                   help="rescale the covariance by chi2/dof (when sigma is not trusted)")
    f.add_argument("--out", default=default_out("fit"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    f.set_defaults(func=run_fit)

    y = subparsers.add_parser(
        "synth", help="write a simulated (synthetic) measured profile",
        description="Solve the scene and write sqrt(T)/dU at the cell centres with Gaussian "
                    "noise, in the format `gasgrain fit` reads, labelled as simulated.")
    _scene_args(y)
    y.add_argument("--noise", type=parse_float, required=True, metavar="REL",
                   help="relative noise: sigma = REL * sqrtT (>= 0)")
    y.add_argument("--noise-abs", type=parse_float, default=0.0, metavar="ABS",
                   help="absolute noise added to sigma, in units of dU (default 0)")
    y.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (>= 0)")
    y.add_argument("--out", default=str(Path(default_out("synth")) / "synthetic.csv"),
                   metavar="FILE.csv", help="output CSV file (default: %(default)s)")
    y.set_defaults(func=run_synth)


def load_cell(source, overrides):
    """``(scene, model, params)`` of a Couette scene, 1D or 2D (``geometry.dimensions``);
    :class:`UserError` on any problem. Switches JAX to float64 (the solves need it)."""
    from ..scenes.spec import SceneError, load_scene

    try:
        scene = load_scene(source, overrides)
    except SceneError as exc:
        raise UserError(str(exc)) from None
    from ._run import record_scene

    record_scene(scene)
    if scene.numerics.precision != "float64":
        raise UserError("numerics.precision=float32: the inverse problems run in float64")
    from .. import enable_float64
    from ..scenes.couette import model_from_scene, params_from_scene

    enable_float64()
    return scene, model_from_scene(scene), params_from_scene(scene)


def check_names(names, scene, option="--param") -> tuple:
    """Expanded parameter names; a gas parameter in a dry scene, or a side-wall parameter in
    a 1D scene, is a :class:`UserError`."""
    from inference.parameters import GAS_PARAMS, applies_to, expand_names

    if not names:
        raise UserError(f"{option}: give at least one parameter (e.g. {option} rdiss_scale)")
    try:
        out = expand_names(names)
    except ValueError as exc:
        raise UserError(f"{option}: {exc}") from None
    if scene.dry:
        bad = [n for n in out if n in GAS_PARAMS]
        if bad:
            raise UserError(f"{option} {bad[0]}: the scene is dry (flow.stokes=inf), so the gas "
                            f"parameters have no effect; set flow.stokes to a finite value")
    dims = scene.geometry.dimensions
    bad = [n for n in out if not applies_to(n, dims)]
    if bad:
        raise UserError(f"{option} {bad[0]}: a side-wall parameter has no effect in a 1D scene "
                        f"(set geometry.dimensions=2)")
    return out


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")


def _finite_summary(v):
    return v if (not isinstance(v, float) or math.isfinite(v)) else None


def run_sensitivity(args) -> int:
    from inference.parameters import GAS_PARAMS, check_value, resolve_name
    from inference.sensitivity import parse_sweep

    scene, model, params = load_cell(args.scene, args.overrides)
    names = check_names(args.params, scene)
    out = Path(args.out)
    _check_out_dir(out)
    if not 1 <= args.chunk <= 4096:
        raise UserError(f"--chunk={args.chunk} must be in [1, 4096]")
    key = values = None
    log = False
    if args.sweep:
        try:
            raw, values, log = parse_sweep(args.sweep)
            key = resolve_name(raw)
        except ValueError as exc:
            raise UserError(str(exc) if str(exc).startswith("--sweep") else
                            f"--sweep: {exc}") from None
        if key == "k1":
            raise UserError("--sweep k1: sweep one coefficient (k1_0 ... k1_3)")
        if scene.dry and key in GAS_PARAMS:
            raise UserError(f"--sweep {key}: the scene is dry (flow.stokes=inf)")
        check_names([key], scene, option="--sweep")
        for v in values:
            try:
                check_value(key, float(v))
            except ValueError as exc:
                raise UserError(f"--sweep: {exc}") from None

    from inference.sensitivity import sensitivity_map

    sm = sensitivity_map(model, params, names, key, values, check_fd=args.check_fd,
                         chunk=args.chunk, progress=True)
    label = key or "point"
    cols = [label, "r_over_d", "sqrtT_over_dU"] + [f"dlnsqrtT_dln_{n}" for n in names]
    nb, nr = sm.y.shape
    table = np.column_stack([
        np.repeat(sm.sweep_values, nr), np.tile(sm.r_over_d, nb), sm.y.ravel(),
        *[sm.S[:, :, k].ravel() for k in range(len(names))],
    ])
    import jax

    summary = dict(
        scene=scene.name, params=list(names),
        sweep=dict(key=key, values=sm.sweep_values.tolist() if key else [], log=log),
        converged=sm.ok.tolist(), all_converged=bool(sm.ok.all()),
        sensitivity="dln(sqrtT)/dln(param) (implicit forward-mode gradients)",
        cells=model.grid.n, dimensions=model.dimensions, devices=len(jax.devices()),
        quantity=("depth-averaged sqrt(T)/dU" if model.nz else "sqrt(T)/dU"),
    )
    if args.check_fd:
        summary["fd_max_rel_diff"] = _finite_summary(sm.fd_max_rel_diff)
    with OutputStage(out) as st:
        np.savetxt(st.path("sensitivity.csv"), table, fmt="%.10g", delimiter=",",
                   header=",".join(cols), comments="")
        st.write_json("summary.json", summary)
        _plot_sensitivity(sm, st.path("sensitivity.png"), log, scene.name)
    if not sm.ok.any():
        raise NotConvergedError(f"{scene.name}: no sweep point converged; wrote {out}")
    msg = f"{scene.name}: sensitivities of {', '.join(names)} at {nb} point(s)"
    if args.check_fd:
        msg += f"; fd_max_rel_diff {sm.fd_max_rel_diff:.2e}"
    print(msg + f"; wrote {', '.join(st.names)} to {out}")
    if not sm.ok.all():
        print(f"gasgrain: warning: {int((~sm.ok).sum())} sweep point(s) did not converge "
              "(their rows in sensitivity.csv have empty fields; see summary.json converged)",
              file=sys.stderr)
    return 0


def _plot_sensitivity(sm, path, log, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = len(sm.names)
    fig, axes = plt.subplots(1, p, figsize=(4.2 * p, 3.6), squeeze=False)
    for k, ax in enumerate(axes[0]):
        S = np.where(sm.ok[:, None], sm.S[:, :, k], np.nan)
        if sm.sweep_key is None or S.shape[0] == 1:
            ax.plot(sm.r_over_d, S[0])
            ax.set_ylabel("dln sqrtT / dln p")
        else:
            vmax = np.nanmax(np.abs(S)) or 1.0
            m = ax.pcolormesh(sm.r_over_d, sm.sweep_values, S, shading="nearest",
                              cmap="RdBu_r", vmin=-vmax, vmax=vmax)
            fig.colorbar(m, ax=ax)
            ax.set_ylabel(sm.sweep_key)
            if log:
                ax.set_yscale("log")
        ax.set_xlabel("r/d")
        ax.set_title(f"dln sqrtT / dln {sm.names[k]}", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _parse_init(items, names) -> dict:
    from inference.parameters import check_value, resolve_name

    init = {}
    for item in items:
        key, eq, text = str(item).partition("=")
        try:
            name = resolve_name(key)
        except ValueError as exc:
            raise UserError(f"--init {item}: {exc}") from None
        if not eq or name not in names:
            raise UserError(f"--init {item}: must look like NAME=VALUE with NAME a fitted "
                            f"parameter ({', '.join(names)})")
        try:
            value = float(text)
            check_value(name, value)
        except ValueError as exc:
            raise UserError(f"--init {item}: {exc}") from None
        init[name] = value
    return init


def run_fit(args) -> int:
    from inference.fit import fit_profile, profile_likelihood
    from inference.measured import read_profile_csv
    from inference.parameters import resolve_name

    scene, model, params = load_cell(args.scene, args.overrides)
    names = check_names(args.params, scene)
    try:
        data = read_profile_csv(args.measured)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    from inference.measured import check_against_scene

    try:
        check_against_scene(data, scene, str(args.measured))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if len(data) <= len(names):
        raise UserError(f"{args.measured}: {len(data)} rows cannot determine {len(names)} "
                        "parameters (need more rows than parameters)")
    init = _parse_init(args.init, names)
    prof = None
    if args.profile:
        try:
            prof = resolve_name(args.profile)
        except ValueError as exc:
            raise UserError(f"--profile: {exc}") from None
        if prof not in names:
            raise UserError(f"--profile {prof}: must be one of the fitted parameters "
                            f"({', '.join(names)})")
    if args.max_iter is not None and not 1 <= args.max_iter <= 100000:
        raise UserError(f"--max-iter={args.max_iter} must be in [1, 100000]")
    out = Path(args.out)
    _check_out_dir(out)

    res = fit_profile(model, params, data, names, init=init, method=args.method,
                      max_iter=args.max_iter, scale_covariance=args.scale_covariance)
    doc = res.to_dict()
    doc.update(scene=scene.name, measured=str(args.measured), simulated_data=data.simulated,
               init={n: init.get(n) for n in names}, dimensions=model.dimensions,
               quantity=("sqrt(T)/dU at (r, z)" if data.z_over_d is not None else
                         "depth-averaged sqrt(T)/dU" if model.nz else "sqrt(T)/dU"))
    if prof is not None and res.converged:
        pl = profile_likelihood(model, params, data, names, prof, res)
        doc["profile_likelihood"] = dict(
            name=prof, values=pl["values"].tolist(),
            delta_chi2=[_finite_summary(float(v)) for v in pl["delta_chi2"]],
            interval_68=pl["interval"])
    with OutputStage(out) as st:
        st.write_json("fit.json", doc)
        cols = [data.r_over_d, data.sqrtT_over_dU, data.sigma, res.y_model, res.residuals]
        head = "r_over_d,sqrtT_over_dU,sigma,model_sqrtT_over_dU,normalised_residual"
        if data.z_over_d is not None:
            cols, head = cols + [data.z_over_d], head + ",z_over_d"
        np.savetxt(st.path("fit.csv"), np.column_stack(cols), fmt="%.10g", delimiter=",",
                   comments="", header=head)
        _plot_fit(data, res, st.path("fit.png"), scene.name)
    text = ", ".join(f"{n} = {v:.6g} ± {s:.2g}" for n, v, s in
                     zip(res.names, res.values, res.stderr))
    if not res.converged:
        raise NotConvergedError(f"{scene.name}: fit did not converge ({res.message}); "
                                f"wrote {out}")
    print(f"{scene.name}: {text}; chi2/dof {res.chi2_per_dof:.3g}, {res.iterations} "
          f"iterations, {res.n_forward_solves} forward solves; wrote {', '.join(st.names)} "
          f"to {out}")
    return 0


def _plot_fit(data, res, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(6, 5), sharex=True,
                               gridspec_kw=dict(height_ratios=[3, 1]))
    label = "simulated data" if data.simulated else "data"
    a.errorbar(data.r_over_d, data.sqrtT_over_dU, data.sigma, fmt="o", ms=3, label=label)
    o = np.argsort(res.r_over_d)
    a.plot(res.r_over_d[o], res.y_model[o], "-", label="fit")
    a.set_ylabel("sqrt(T)/dU")
    a.legend(fontsize=8)
    pars = ", ".join(f"{n}={v:.4g}±{s:.2g}" for n, v, s in zip(res.names, res.values,
                                                               res.stderr))
    a.set_title(f"{title}: {pars}; chi2/dof={res.chi2_per_dof:.3g}", fontsize=8)
    b.axhline(0.0, color="k", lw=0.5)
    b.plot(res.r_over_d, res.residuals, "o", ms=3)
    b.set_ylabel("(model-data)/sigma")
    b.set_xlabel("r/d")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_synth(args) -> int:
    from inference.measured import synthesize, write_profile_csv
    from inference.parameters import SCALAR_NAMES, get_value

    scene, model, params = load_cell(args.scene, args.overrides)
    for name, v in (("--noise", args.noise), ("--noise-abs", args.noise_abs)):
        if not (math.isfinite(v) and 0.0 <= v <= 10.0):
            raise UserError(f"{name}={v} must be in [0, 10]")
    if args.noise == 0.0 and args.noise_abs == 0.0:
        raise UserError("--noise=0 and --noise-abs=0: give a positive noise level")
    if args.seed < 0:
        raise UserError(f"--seed={args.seed} must be >= 0")
    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise UserError(f"--out {out}: must be a .csv file name")
    if out.is_dir():
        raise UserError(f"--out {out}: is a folder; give a file name such as {out}/data.csv")
    truth = {n: float(get_value(params, n)) for n in SCALAR_NAMES
             if not (n == "stokes" and scene.dry)}
    shown = [k for k in ("rdiss_scale", "stokes", "nu_mean", "e", "e_w") if k in truth]
    label = f"{scene.name} {' '.join('--set ' + o for o in args.overrides)}".strip()
    try:
        data = synthesize(model, params, args.noise, args.seed, noise_abs=args.noise_abs,
                          label=label, truth={k: truth[k] for k in shown})
    except RuntimeError as exc:
        raise NotConvergedError(f"{scene.name}: {exc}") from None
    from ..scenes.spec import scene_to_dict

    with OutputStage(out.parent if str(out.parent) else Path(".")) as st:
        write_profile_csv(st.path(out.name), data)
        st.write_json(out.with_suffix(".json").name, dict(
            simulated=True, generator="gasgrain synth", noise_rel=args.noise,
            noise_abs=args.noise_abs, seed=args.seed, true_parameters=truth,
            scene=scene_to_dict(scene), rows=len(data)))
    print(f"{scene.name}: wrote SIMULATED profile ({len(data)} rows, noise {args.noise:g}, "
          f"seed {args.seed}) to {out} and {out.with_suffix('.json')}")
    return 0
