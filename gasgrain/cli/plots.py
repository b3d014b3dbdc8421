"""Figures written by ``gasgrain solve``: the radial profile and, in 2D, the field maps.

matplotlib is imported inside each function with the Agg backend, so importing this module is
cheap and no display is needed. :func:`profile_figure` and :func:`fields_figure` build and
return the :class:`matplotlib.figure.Figure`; :func:`plot_profile` and :func:`plot_fields`
write it as one PNG to ``path``.

Axes carry physical names with the scale of each quantity (lengths in grain diameters d,
speeds in the wall speed difference ΔU, so every plotted number is dimensionless). The
coordinate of the planar cell is the distance x from the inner bump plane, that of the
annulus the radius r. The validity block is drawn apart from the data: on the profile a strip
axis under the data with one row per violated criterion (and a grey row per geometry note,
:func:`gasgrain.scenes.validity.draw_strips`); on the field maps an outline per criterion and
a sparse hatch over the jammed cells (:func:`gasgrain.scenes.validity.shade_field`). The
profile of a 2D cell is its depth average, and its axis labels say so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np


__all__ = ["plot_profile", "plot_fields", "profile_figure", "fields_figure", "LABELS",
           "coordinate_label"]

#: column -> (physical name, symbol with its scale): the axis and colour-bar labels.
LABELS = {
    "sqrtT_over_dU": ("fluctuation speed", r"$\sqrt{T}/\Delta U$"),
    "T_over_dU2": ("granular temperature", r"$T/\Delta U^2$"),
    "nu": ("solid volume fraction", r"$\nu$"),
    "us_over_dU": ("mean solid velocity", r"$u_s/\Delta U$"),
    "ug_over_dU": ("mean gas velocity", r"$u_g/\Delta U$"),
}
# the three profile panels; u_g shares the last panel with u_s
_PANELS = ("sqrtT_over_dU", "nu", "us_over_dU")
# the field maps, in this order (T is shown through sqrt(T))
_MAPS = ("sqrtT_over_dU", "nu", "us_over_dU", "ug_over_dU")
_COORDS = ("r_over_d", "z_over_d", "r", "z", "x_over_d", "y_over_d")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def coordinate_label(planar: bool = False) -> str:
    """The x-axis label of a profile: radius r/d, or for the planar cell the distance x/d
    from the inner bump plane."""
    if planar:
        return r"distance from the inner bump plane $x/d$"
    return r"radius $r/d$"


def _label(column: str, depth_averaged: bool = False) -> str:
    name, symbol = LABELS.get(column, (column.replace("_", " "), ""))
    text = f"{name} {symbol}".strip()
    return f"depth-averaged\n{text}" if depth_averaged else text


def _strip_rows(validity) -> int:
    from ..scenes.validity import GEOMETRY_CRITERIA

    block = validity.block if hasattr(validity, "block") else validity
    crit = block["criteria"]
    notes = sum(1 for n in GEOMETRY_CRITERIA if crit.get(n, {}).get("exceeded"))
    return len(block["violated"]) + notes


def profile_figure(profile: Mapping[str, np.ndarray], *, planes: Sequence[float] = (),
                   title: str = "", validity=None, planar: bool = False,
                   depth_averaged: bool = False):
    """The profile figure: √T/ΔU, ν and u_s/ΔU (with u_g/ΔU when present) against r/d (x/d
    for the planar cell), and under them the validity strips when ``validity`` is given.

    Parameters
    ----------
    profile : mapping of column name -> 1D array
        Needs ``r_over_d``, ``sqrtT_over_dU``, ``nu``, ``us_over_dU``; ``ug_over_dU`` optional.
    planes : positions (in d) of the bump-centre planes, drawn as dotted lines.
    title : figure title.
    validity : the ``validity`` block of the solution (or a
        :class:`gasgrain.scenes.validity.Validity`), optional: one strip row per violated
        criterion over the r intervals where it is violated, one grey row per geometry note.
    planar : the planar cell (x axis: distance from the inner bump plane).
    depth_averaged : the profile is the depth average of a 2D cell (the labels say so).
    """
    plt = _pyplot()
    r = np.asarray(profile["r_over_d"], dtype=float)
    rows = _strip_rows(validity) if validity is not None else 0
    heights = [3.0, 3.0, 3.0]
    if validity is not None:
        heights.append(0.55 + 0.32 * max(rows, 1))
    fig, axes = plt.subplots(len(heights), 1, figsize=(6.4, 0.8 + 0.72 * sum(heights)),
                             sharex=True, constrained_layout=True,
                             gridspec_kw=dict(height_ratios=heights))
    gas = "ug_over_dU" in profile
    for ax, column in zip(axes, _PANELS):
        ax.plot(r, np.asarray(profile[column]), "-", color="C0",
                label="solids" if column == "us_over_dU" else None)
        label = _label(column, depth_averaged)
        if column == "us_over_dU" and gas:
            ax.plot(r, np.asarray(profile["ug_over_dU"]), "--", color="C1", label="gas")
            ax.legend(loc="best", fontsize="small")
            label = ("depth-averaged\n" if depth_averaged else "") + r"mean velocity $u/\Delta U$"
        for x in planes:
            ax.axvline(float(x), color="0.5", lw=0.8, ls=":")
        ax.set_ylabel(label, fontsize="small")
        ax.grid(alpha=0.3)
    lo = min([float(r.min())] + [float(x) for x in planes])
    hi = max([float(r.max())] + [float(x) for x in planes])
    if validity is not None:
        from ..scenes.validity import draw_strips

        draw_strips(axes[3], validity, (lo, hi))
    axes[-1].set_xlim(lo, hi)
    xlabel = coordinate_label(planar)
    axes[-1].set_xlabel(xlabel + ("  (dotted: bump-centre planes)" if planes else ""))
    if title:
        fig.suptitle(title + ("\n(depth averages of the 2D cell)" if depth_averaged else ""),
                     fontsize="medium")
    return fig


def plot_profile(profile: Mapping[str, np.ndarray], path: str | Path, **kwargs) -> None:
    """Write :func:`profile_figure` (same keyword arguments) to the PNG ``path``."""
    plt = _pyplot()
    fig = profile_figure(profile, **kwargs)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _split_fields(fields: Mapping[str, np.ndarray]):
    arrays = {k: np.asarray(v) for k, v in fields.items()}
    coords = {k: v for k, v in arrays.items() if k in _COORDS or v.ndim == 1}
    maps = {k: v for k, v in arrays.items() if k not in coords and v.ndim == 2}
    order = [k for k in _MAPS if k in maps]
    shown = order + [k for k in maps if k not in order and not (
        k == "T_over_dU2" and "sqrtT_over_dU" in maps)]
    return coords, {k: maps[k] for k in shown}


def fields_figure(fields: Mapping[str, np.ndarray], *, title: str = "", validity=None,
                  planar: bool = False):
    """One colour map per field of a 2D (r, z) solution: √T/ΔU, ν, u_s/ΔU (and u_g/ΔU), each
    against r/d (x/d planar) and the height z/d, with a labelled colour bar; T/ΔU² is shown
    through √T. Other 2D arrays follow, under their own names.

    ``fields``: ``r_over_d`` (nr,), ``z_over_d`` (nz,) and maps of shape (nr, nz); without
    the coordinates the maps are drawn against cell indices. ``validity`` (a
    :class:`gasgrain.scenes.validity.Validity`, optional): the cells where a local criterion
    is violated are outlined on every map (the jammed cells also sparsely hatched), with one
    legend for the figure under the maps. There are as many panels as maps (no empty panels)."""
    plt = _pyplot()
    coords, maps = _split_fields(fields)
    n = max(len(maps), 1)
    ncols = 2 if n == 4 else min(n, 3)
    nrows = -(-n // ncols)
    fig = plt.figure(figsize=(4.6 * ncols, 3.5 * nrows + 0.4), constrained_layout=True)
    gs = fig.add_gridspec(nrows, ncols)
    r = coords.get("r_over_d")
    z = coords.get("z_over_d")
    outlined: list[str] = []
    for k, (name, value) in enumerate(maps.items()):
        ax = fig.add_subplot(gs[k // ncols, k % ncols])
        fits = (r is not None and z is not None and value.shape == (np.size(r), np.size(z)))
        if fits:
            x, y = np.asarray(r, float), np.asarray(z, float)
            xlabel = coordinate_label(planar)
            ylabel = r"axial position $z/d$ (side walls at the ends)"
        else:
            x, y = np.arange(value.shape[0]), np.arange(value.shape[1])
            xlabel, ylabel = "radial cell index", "axial cell index"
        mesh = ax.pcolormesh(x, y, value.T, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=_label(name))
        if validity is not None and hasattr(validity, "masks") and fits:
            from ..scenes.validity import shade_field

            for n in shade_field(ax, x, y, validity, legend=False):
                if n not in outlined:
                    outlined.append(n)
        ax.set_title(LABELS.get(name, (name.replace("_", " "),))[0], fontsize="small")
        ax.set_xlabel(xlabel, fontsize="small")
        ax.set_ylabel(ylabel, fontsize="small")
    if outlined:
        from ..scenes.validity import outline_handles

        fig.legend(handles=outline_handles(outlined), loc="outside lower center",
                   ncols=len(outlined), fontsize="small",
                   title="outlined: outside the theory" + (
                       " (hatched: jammed)" if "packing" in outlined else ""),
                   title_fontsize="small")
    if not maps:
        ax = fig.add_subplot(gs[0, 0])
        ax.text(0.5, 0.5, "no 2D fields", ha="center", va="center")
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def plot_fields(fields: Mapping[str, np.ndarray], path: str | Path, **kwargs) -> None:
    """Write :func:`fields_figure` (same keyword arguments) to the PNG ``path``."""
    plt = _pyplot()
    fig = fields_figure(fields, **kwargs)
    fig.savefig(path, dpi=110)
    plt.close(fig)
