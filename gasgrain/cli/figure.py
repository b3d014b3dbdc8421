"""``gasgrain figure NAME``: reproduce a figure of the source papers.

Figures are kept in a registry, :data:`FIGURES`: each entry is a :class:`Figure` with a help
line, a function adding its options to its sub-parser, and a runner taking the argparse
namespace. Register a new one with :func:`register`.

``gasgrain figure fig2 [--scene SCENE] [--set KEY=VALUE ...] [--stokes inf --stokes 50 ...]
[--slip-threshold 0.01] [--out DIR]`` — P1 Fig. 2 (:mod:`gasgrain.studies.fig2`): the
depth-averaged sqrt(T)/dU against r/d in the 2D (r, z) cell for Stokes numbers from dry (inf)
down to viscous-dominated (default inf, 1000, 300, 100, 50, 40), warm-started in decreasing St,
with ``geometry.dimensions=2`` and ``effects.gas_momentum=true`` unless ``--set`` says otherwise
(``flow.stokes`` is chosen with ``--stokes``). Writes ``fig2.csv`` (long format, columns
``stokes, r_over_d, sqrtT_over_dU, nu, us_over_dU, ug_over_dU, ug_minus_us_max_over_dU``; the
gas columns are ``nan`` for the dry cell), ``fig2.png`` (r/d axis inverted as in P1: outer bumps
at 114d left, inner at 105d right) and ``summary.json`` (per St: converged, Newton iterations,
largest |u_g - u_s|/dU and where, slip-layer width in d, the validity block and its warnings,
also on stderr), and prints a table. A Stokes number
that does not converge is reported, not fatal; if none converges only ``summary.json`` is
written (exit 3).

``gasgrain figure fig3 [--dimensions 2|1] [--scene SCENE] [--set KEY=VALUE ...] [--nu 0.05
--nu 0.40] [--delta 0.2] [--out DIR]`` — P1 Fig. 3 (:mod:`inference.fig3`): relative variation
of the depth-averaged sqrt(T)/dU profile when R_diss changes by ±delta, re-solved and predicted
to first order from implicit gradients, at the Fig. 2 conditions (St = 50). By default on P1's
2D (r, z) cell (scene ``microgravity-cell``, 64 x 16; a coarser grid with ``--set
geometry.cells=32 --set geometry.cells_z=8``); ``--dimensions 1`` uses the radial-only cell
(default scene ``microgravity-cell-1d``) for comparison; with ``--scene`` and ``--dimensions``
both given, ``geometry.dimensions`` is set before the ``--set`` overrides. Writes ``fig3.png``
(the radius of the largest response marked), ``fig3.csv`` (columns ``nu_mean, r_over_d,
sqrtT_over_dU, resolved_plus, resolved_minus, first_order_plus, first_order_minus``) and
``summary.json`` (per case: largest variation and the r/d where it occurs, largest re-solved
vs first-order difference).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._common import NotConvergedError, OutputStage, UserError, default_out, parse_float


__all__ = ["Figure", "FIGURES", "register", "add_parser", "run_fig2", "run_fig3"]


@dataclasses.dataclass(frozen=True)
class Figure:
    """One reproducible figure: ``add_arguments(parser)`` and ``run(args) -> exit code``."""

    help: str
    add_arguments: Callable
    run: Callable


FIGURES: dict[str, Figure] = {}


def register(name: str, help: str, add_arguments: Callable, run: Callable) -> None:
    """Add a figure to :data:`FIGURES` (its sub-parser is built by :func:`add_parser`)."""
    FIGURES[name] = Figure(help, add_arguments, run)


def add_parser(subparsers) -> None:
    """Register ``figure`` with one sub-command per entry of :data:`FIGURES`."""
    p = subparsers.add_parser(
        "figure", help="reproduce a figure of the source papers",
        description="Reproduce a figure of the source papers: " + ", ".join(
            f"{k} ({_escape(f.help)})" for k, f in FIGURES.items()))
    sub = p.add_subparsers(dest="figure", metavar="NAME", parser_class=type(p))
    for name, fig in FIGURES.items():
        q = sub.add_parser(name, help=_escape(fig.help), description=_escape(fig.help))
        fig.add_arguments(q)
        q.add_argument("--out", default=default_out(f"figure-{name}"), metavar="DIR",
                       help="output folder (default: %(default)s)")
        q.set_defaults(func=fig.run)
    p.set_defaults(func=_no_figure)


def _escape(text: str) -> str:
    """A help line as argparse wants it: a literal ``%`` written ``%%`` (help strings are
    %-format templates; ``(+-20 %)`` crashed ``gasgrain figure --help``)."""
    return text.replace("%", "%%")


def _no_figure(args) -> int:
    raise UserError(f"figure: name a figure ({', '.join(FIGURES)})")


# --------------------------------------------------------------------------- fig2
# outputs of ``figure fig2``: removed from --out when a run writes only summary.json
_FIG2_FILES = ("fig2.csv", "fig2.png", "summary.json")


def _fig2_arguments(q) -> None:
    from ..studies.fig2 import SLIP_THRESHOLD

    q.add_argument("--scene", default="microgravity-cell", metavar="SCENE",
                   help="base scene, an annulus (default %(default)s: P1 Fig. 2 conditions)")
    q.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable; "
                        "geometry.dimensions=2 and effects.gas_momentum=true unless set)")
    q.add_argument("--stokes", dest="stokes", action="append", type=parse_float, default=None,
                   metavar="ST", help="Stokes number(s), inf = dry (repeatable; default: inf, "
                                      "1000, 300, 100, 50, 40)")
    q.add_argument("--slip-threshold", type=parse_float, default=SLIP_THRESHOLD, metavar="S",
                   help="|u_g - u_s|/dU above which the slip counts as not small, for the "
                        "slip-layer width (default %(default)s)")


def run_fig2(args) -> int:
    """Validate everything (exit 2, no files), run :func:`~gasgrain.studies.fig2.fig2_study`,
    write fig2.csv, fig2.png and summary.json; exit 3 (summary.json only) if no St converged."""
    from .. import enable_float64

    enable_float64()
    from ..scenes.spec import SceneError, load_scene
    from ..studies import fig2 as study
    from ._run import record_scene

    for item in args.overrides:
        if str(item).partition("=")[0].strip() == "flow.stokes":
            raise UserError("--set flow.stokes: the study sweeps St; choose the values with "
                            "--stokes (e.g. --stokes inf --stokes 50)")
    forced = ["geometry.dimensions=2", "effects.gas_momentum=true"]  # later --set wins
    try:
        scene = load_scene(args.scene, forced + list(args.overrides))
        record_scene(scene)
        study.check_scene(scene)
        values = study.check_stokes(args.stokes or study.DEFAULT_STOKES, name="--stokes")
    except (SceneError, ValueError) as exc:
        raise UserError(str(exc)) from None
    if not 0.0 < args.slip_threshold < 1.0:
        raise UserError(f"--slip-threshold={args.slip_threshold} is outside the allowed range "
                        "(0, 1)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")

    result = study.fig2_study(scene, values, progress=True, slip_threshold=args.slip_threshold)
    summary = result.summary()
    if not result.any_converged:
        with OutputStage(out) as st:
            st.write_json("summary.json", summary)
        for name in _FIG2_FILES:
            if name not in st.names and (out / name).is_file():
                (out / name).unlink()
        raise NotConvergedError(
            f"fig2: no Stokes number converged ({', '.join(c.label for c in result.cases)}); "
            f"try larger --stokes values or a coarser grid; wrote {out / 'summary.json'}",
            files={"summary.json": out / "summary.json"})
    sc = scene
    title = (f"P1 Fig. 2: {sc.name}, nu_mean={sc.flow.nu_mean:g}, g0={sc.material.g0}, "
             f"{sc.geometry.cells}x{sc.geometry.cells_z} cells")
    with OutputStage(out) as st:
        study.write_csv(result, st.path("fig2.csv"))
        st.write_json("summary.json", summary)
        study.plot_fig2(result, st.path("fig2.png"), title=title)
    print(result.table())
    for c in result.cases:
        if not c.converged:
            print(f"gasgrain: warning: fig2: {c.label} did not converge (left out of fig2.csv "
                  "and fig2.png)", file=sys.stderr)
        for w in c.warnings:  # the validity block of each St (summary.json: cases[].validity)
            print(f"gasgrain: warning: fig2: {c.label}: {w}", file=sys.stderr)
    width = summary["slip_layer_width_max_over_d"]
    if width is not None:
        print(f"|u_g - u_s| >= {result.slip_threshold:g} dU only within {width:.3g} d of a "
              "boundary (P1: within about one diameter)")
    print(f"wrote {', '.join(st.names)} to {out}")
    return 0


# --------------------------------------------------------------------------- fig3
FIG3_SCENES = {2: "microgravity-cell", 1: "microgravity-cell-1d"}


def _fig3_arguments(q) -> None:
    q.add_argument("--dimensions", type=int, choices=(1, 2), default=None,
                   help="2: P1's (r, z) cell (default); 1: the radial-only cell, for comparison")
    q.add_argument("--scene", default=None, metavar="SCENE",
                   help="base scene (default: microgravity-cell, or microgravity-cell-1d with "
                        "--dimensions 1; P1 Fig. 2 conditions)")
    q.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable)")
    q.add_argument("--nu", dest="nu", action="append", type=parse_float, default=None,
                   metavar="NU", help="mean solid fraction(s) (default: 0.05 and 0.40)")
    q.add_argument("--delta", type=parse_float, default=0.2,
                   help="relative change of R_diss (default %(default)s)")


def run_fig3(args) -> int:
    from .inference import load_cell

    overrides = list(args.overrides)
    if args.scene is None:
        source = FIG3_SCENES[args.dimensions or 2]
    else:
        source = args.scene
        if args.dimensions is not None:
            overrides.insert(0, f"geometry.dimensions={args.dimensions}")  # later --set wins
    scene, model, params = load_cell(source, overrides)
    if scene.dry:
        raise UserError("flow.stokes=inf: Fig. 3 needs the gas (a finite flow.stokes)")
    if not model.effects.gas_dissipation:
        raise UserError("effects.gas_dissipation=false: Fig. 3 varies R_diss, which needs it")
    nus = args.nu or [0.05, 0.40]
    from ..scenes.couette.parameters import check_scene_value
    from ..scenes.spec import SceneError

    for nu in nus:
        try:
            check_scene_value("--nu", "flow.nu_mean", nu)  # the table's bounds of nu_mean
        except SceneError as exc:
            raise UserError(str(exc)) from None
    if not 0.0 < args.delta < 1.0:
        raise UserError(f"--delta={args.delta} is outside the allowed range (0, 1)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")

    from inference.fig3 import fig3_cases

    cases = fig3_cases(model, params, nus, args.delta, progress=True)
    g0 = scene.material.g0
    note = "" if g0 == "carnahan_starling" else (
        f"g0 = {g0} (P1 used Carnahan-Starling, which lets nu pass random close packing in "
        "the dense outer layer at nu_mean 0.40)")
    summary = dict(
        scene=scene.name, stokes=scene.flow.stokes, g0=g0, note=note, delta=args.delta,
        dimensions=model.dimensions, cells=model.nr,
        cells_z=(model.nz if model.dimensions == 2 else None),
        profile=("depth average of sqrt(T)/dU over z" if model.dimensions == 2
                 else "sqrt(T)/dU"),
        effects=dataclasses.asdict(model.effects),
        quantity="relative variation of sqrt(T)/dU when R_diss -> (1 +- delta) R_diss",
        cases=[c.summary() for c in cases],
    )
    rows = [np.column_stack([np.full(c.y.shape, c.nu_mean), c.r_over_d, c.y, c.resolved_plus,
                             c.resolved_minus, c.first_order_plus, c.first_order_minus])
            for c in cases]
    grid = f"{model.nr} x {model.nz}" if model.dimensions == 2 else f"{model.nr}"
    title = f"P1 Fig. 3: {scene.name} ({model.dimensions}D, {grid}), St={scene.flow.stokes:g}, g0={g0}, R_diss x (1±{args.delta:g})"
    with OutputStage(out) as st:
        np.savetxt(st.path("fig3.csv"), np.vstack(rows), fmt="%.10g", delimiter=",",
                   comments="", header="nu_mean,r_over_d,sqrtT_over_dU,resolved_plus,"
                                       "resolved_minus,first_order_plus,first_order_minus")
        st.write_json("summary.json", summary)
        _plot_fig3(cases, st.path("fig3.png"), title)
    for c in cases:
        print(f"nu_mean {c.nu_mean:g}: max |variation| {c.max_abs_variation:.3g} at r/d "
              f"{c.r_max_response:.4g}, max |re-solved - first order| "
              f"{c.max_abs_difference:.2g}")
    if not all(c.converged for c in cases):
        raise NotConvergedError(f"fig3: a solve did not converge; wrote {out}")
    print(f"wrote {', '.join(st.names)} to {out}")
    return 0


def _plot_fig3(cases, path, title) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 4), squeeze=False)
    for ax, c in zip(axes[0], cases):
        ax.axhline(0.0, color="k", lw=0.5)
        ax.plot(c.r_over_d, c.resolved_plus, "C0-", label=f"re-solved +{c.delta:g}")
        ax.plot(c.r_over_d, c.first_order_plus, "C0--", label="first order")
        ax.plot(c.r_over_d, c.resolved_minus, "C3-", label=f"re-solved -{c.delta:g}")
        ax.plot(c.r_over_d, c.first_order_minus, "C3--", label="first order")
        ax.axvline(c.r_max_response, color="0.5", lw=0.8, ls=":",
                   label=f"largest response, r/d={c.r_max_response:.4g}")
        ax.set_title(f"nu_mean={c.nu_mean:g}; max|var|={c.max_abs_variation:.2g} at "
                     f"r/d={c.r_max_response:.4g}; max|diff|={c.max_abs_difference:.2g}",
                     fontsize=8)
        ax.set_xlabel("r/d")
        ax.set_ylabel("relative variation of sqrt(T)/dU")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


register("fig2", "P1 Fig. 2: depth-averaged sqrt(T)/dU against r/d from dry to St = 40, "
                 "with the gas-solid slip layer", _fig2_arguments, run_fig2)
register("fig3", "P1 Fig. 3: sensitivity of the sqrt(T) profile to R_diss (+-20 %)",
         _fig3_arguments, run_fig3)
