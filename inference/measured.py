r"""Measured temperature profiles: the CSV format, synthetic data, interpolation onto the grid.

Format (read by ``gasgrain fit``, written by ``gasgrain synth``): a text file with optional
comment lines starting with ``#`` (anywhere), then one header row naming at least the columns

=================  =======================================================================
``r_over_d``       radial position r/d, in the coordinate of the scene's profile (the radius
                   for the annulus, 0 ... gap for the planar cell)
``sqrtT_over_dU``  measured :math:`\sqrt{T}/\Delta U` (depth-averaged; P1 plots this)
``sigma``          its standard uncertainty (1σ, same units, > 0)
=================  =======================================================================

in any order (other columns are ignored), comma-separated, one row per measurement point.
A header cell may carry the column's unit in brackets, ``r_over_d [d]``; the unit must be the
column's own (:data:`UNITS`: ``[d]`` for positions in particle diameters, ``[dU]`` for
:math:`\sqrt{T}/\Delta U` and sigma, ``[1]`` or ``[-]`` for any of these dimensionless
columns), otherwise the file is rejected naming the column and the unit expected: values in
another unit (``[mm]``) are never read as if they were in d. The values must be physical:
:math:`\sqrt{T}/\Delta U \ge 0` and, in an optional ``nu`` column (the measured solid
fraction, read only to be checked), :math:`0 \le \nu < 1`.
A depth-averaged profile from a 2D measurement or simulation is given in the same form: for
a 2D scene the model quantity is the depth average of :math:`\sqrt{T}/\Delta U` at each r.
An optional column

=================  =======================================================================
``z_over_d``       depth position z/d in [0, depth] of a point value (2D scenes only): the
                   row is then :math:`\sqrt{T}/\Delta U` at (r, z), bilinearly interpolated
                   from the cell centres, instead of the depth average
=================  =======================================================================

selects point values (all rows or none).
Synthetic files carry a ``# SIMULATED DATA`` comment block with the generating scene, the
true parameter values, the noise model and the seed.

The model profile lives at the cell centres; :func:`interpolation_matrix` maps it linearly to
the measured positions (held constant beyond the first and last centres, i.e. within half a
cell of the bump planes), so the fit's Jacobian is ``W @ J``; point values use the bilinear
:func:`interpolation_matrix_2d` on the (r, z) centres.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from gasgrain.csvio import header_index

from . import forward


__all__ = ["COLUMNS", "Z_COLUMN", "UNITS", "MeasuredProfile", "read_profile_csv",
           "write_profile_csv", "profile_columns", "profile_comments",
           "synthesize", "interpolation_matrix", "interpolation_matrix_2d", "model_matrix",
           "check_against_scene"]

COLUMNS = ("r_over_d", "sqrtT_over_dU", "sigma")
Z_COLUMN = "z_over_d"  # optional: point values at (r, z) of a 2D scene


@dataclasses.dataclass
class MeasuredProfile:
    """A measured (or simulated) profile; arrays of equal length ``m``."""

    r_over_d: np.ndarray
    sqrtT_over_dU: np.ndarray
    sigma: np.ndarray
    comments: list = dataclasses.field(default_factory=list)
    z_over_d: np.ndarray | None = None  # point values at (r, z); None: depth averages

    @property
    def simulated(self) -> bool:
        return any("SIMULATED" in c for c in self.comments)

    def __len__(self) -> int:
        return int(self.r_over_d.shape[0])


#: Optional columns read when present; each becomes an attribute of the result.
OPTIONAL_COLUMNS: tuple[str, ...] = (Z_COLUMN,)
#: Optional columns read only to be checked (a measured solid fraction beside the profile).
CHECKED_COLUMNS: tuple[str, ...] = ("nu",)

_DIAMETERS = ("d", "1", "-")
_SPEEDS = ("dU", "ΔU", "1", "-")
#: The units a header may give each column (``r_over_d [d]``): the column's own unit.
UNITS: dict[str, tuple[str, ...]] = {
    "r_over_d": _DIAMETERS, Z_COLUMN: _DIAMETERS, "sqrtT_over_dU": _SPEEDS, "sigma": _SPEEDS,
    "nu": ("1", "-"),
}

#: Largest (|sqrtT_over_dU| + 1)/sigma: beyond it the normalised residuals of a fit, and
#: their squares, overflow float64 (chi2 = inf); such a sigma is not an uncertainty.
MAX_VALUE_OVER_SIGMA = 1e150


def _read_table(path: Path):
    """``(comments, header, rows)`` of the file: ``rows`` are ``(line number, cells)``."""
    from gasgrain.csvio import read_text

    comments, header, rows = [], None, []
    for k, line in enumerate(read_text(path).splitlines(), start=1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):
            comments.append(text.lstrip("#").strip())
            continue
        cells = [c.strip() for c in text.split(",")]
        if header is None:
            header = cells
        else:
            rows.append((k, cells))
    return comments, header, rows


def _column_index(path: Path, header: list[str], required, optional) -> dict[str, int]:
    """Column name -> field index (:func:`gasgrain.csvio.header_index`: a duplicated or
    missing column is a ``ValueError`` naming the file); a unit in brackets that is not the
    column's own (:data:`UNITS`) is a ``ValueError`` naming the column and the unit
    expected."""
    names, units = header_index(path, header, tuple(required))
    pos = {name: j for j, name in enumerate(names)}
    index = {c: pos[c] for c in (*required, *optional) if c in pos}
    for c, j in index.items():
        unit = units[j]
        if unit and unit not in UNITS.get(c, (unit,)):
            own = UNITS[c]
            raise ValueError(f"{path}: column {c} has the unit [{unit}]; its values must be in "
                             f"[{own[0]}] (or dimensionless, [1]): convert the column or "
                             f"drop the unit")
    return index


def _parse_rows(path: Path, header, rows, index: dict[str, int]) -> dict[str, np.ndarray]:
    values = {c: [] for c in index}
    for k, cells in rows:
        if len(cells) != len(header):
            raise ValueError(f"{path}: line {k} has {len(cells)} fields, the header "
                             f"{len(header)}")
        for c, j in index.items():
            try:
                v = float(cells[j])
            except ValueError:
                raise ValueError(f"{path}: line {k}, column {c}: not a number: "
                                 f"{cells[j]!r}") from None
            if not np.isfinite(v):
                raise ValueError(f"{path}: line {k}, column {c}: non-finite value "
                                 f"{cells[j]!r}")
            values[c].append(v)
    return {c: np.asarray(v, dtype=float) for c, v in values.items()}


def read_profile_csv(path) -> MeasuredProfile:
    """Read the measured-profile CSV (module docstring).

    Raises ``ValueError`` with one line naming the file, and the line or column at fault:
    unreadable or not UTF-8, no header or no rows, a missing or duplicated column, a field
    count that differs from the header, a cell that is not a finite number, a header unit
    that is not the column's own (:data:`UNITS`), a negative sqrtT_over_dU, a ``nu`` outside
    [0, 1), a sigma that is not > 0 or so small against the value that a fit's residuals
    would overflow.
    """
    path = Path(path)
    comments, header, rows = _read_table(path)
    if header is None or not rows:
        raise ValueError(f"{path}: no data rows (needs a header {','.join(COLUMNS)} and "
                         f"at least one row)")
    index = _column_index(path, header, COLUMNS, OPTIONAL_COLUMNS + CHECKED_COLUMNS)
    cols = _parse_rows(path, header, rows, index)
    y, sigma = cols["sqrtT_over_dU"], cols["sigma"]
    lines = [k for k, _ in rows]
    if np.any(y < 0):
        i = int(np.argmax(y < 0))
        raise ValueError(f"{path}: line {lines[i]}, column sqrtT_over_dU: {y[i]:g} is "
                         "negative (sqrt(T)/dU is >= 0)")
    if "nu" in cols:
        nu = cols["nu"]
        bad = (nu < 0) | (nu >= 1)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ValueError(f"{path}: line {lines[i]}, column nu: {nu[i]:g} is not a solid "
                             "fraction (0 <= nu < 1)")
    if np.any(sigma <= 0):
        raise ValueError(f"{path}: line {lines[int(np.argmax(sigma <= 0))]}: column sigma "
                         "must be > 0")
    with np.errstate(over="ignore", divide="ignore"):
        scale = (np.abs(y) + 1.0) / sigma
    if not np.all(scale <= MAX_VALUE_OVER_SIGMA):
        i = int(np.argmax(~(scale <= MAX_VALUE_OVER_SIGMA)))
        raise ValueError(f"{path}: line {lines[i]}, column sigma: {sigma[i]:g} is too small "
                         f"for sqrtT_over_dU={y[i]:g} (normalised residuals would overflow; "
                         f"(|value| + 1)/sigma must stay below {MAX_VALUE_OVER_SIGMA:g})")
    return MeasuredProfile(cols["r_over_d"], y, sigma, comments, cols.get(Z_COLUMN))


#: The unit of each column as :func:`write_profile_csv` states it on its ``# units:`` line.
WRITTEN_UNITS = {"r_over_d": "d", Z_COLUMN: "d", "sqrtT_over_dU": "dU", "sigma": "dU"}


def profile_columns(data: MeasuredProfile) -> list:
    """``[(name, values), ...]`` of ``data`` in the written order: the coordinates first
    (``r_over_d``, then ``z_over_d`` for point values), then ``sqrtT_over_dU``, ``sigma``."""
    cols = [("r_over_d", data.r_over_d)]
    if data.z_over_d is not None:
        cols.append((Z_COLUMN, data.z_over_d))
    return cols + [("sqrtT_over_dU", data.sqrtT_over_dU), ("sigma", data.sigma)]


def profile_comments(data: MeasuredProfile, dimensions: int | None = None) -> list:
    """The comment lines written before the header: ``data.comments`` and what the profile
    quantity is: point values at (r, z), the depth average of a 2D cell (``dimensions=2``),
    the radial profile of a 1D cell (``dimensions=1``)."""
    what = ("quantity: sqrt(T)/dU at (r, z), point values" if data.z_over_d is not None else
            "quantity: depth-averaged sqrt(T)/dU (2D cell)" if dimensions == 2 else
            "quantity: sqrt(T)/dU (1D radial cell)" if dimensions == 1 else
            "quantity: sqrt(T)/dU, depth-averaged where the cell is 2D")
    kept = [c for c in data.comments if not c.startswith(("quantity:", "units:"))]
    return [*kept, what]


def write_profile_csv(path, data: MeasuredProfile) -> None:
    """Write ``data`` in the measured-profile format: its comments and a ``# units:`` line
    first, then the header and one row per point (coordinates first, ``%.10g``)."""
    cols = profile_columns(data)
    head = "".join(f"# {c}\n" for c in profile_comments(data))
    head += "# units: " + ", ".join(f"{c} [{WRITTEN_UNITS[c]}]" for c, _ in cols) + "\n"
    body = np.column_stack([np.asarray(v, dtype=float) for _, v in cols])
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(head + ",".join(c for c, _ in cols) + "\n")
        np.savetxt(fh, body, fmt="%.10g", delimiter=",")


def interpolation_matrix(r_model, r_data) -> np.ndarray:
    """``W`` (m, n) with ``W @ y_model`` the piecewise-linear interpolant at ``r_data``
    (constant beyond the end points, like ``np.interp``)."""
    r_model = np.asarray(r_model, dtype=float)
    r_data = np.asarray(r_data, dtype=float)
    n = r_model.size
    W = np.zeros((r_data.size, n))
    x = np.clip(r_data, r_model[0], r_model[-1])
    j = np.clip(np.searchsorted(r_model, x, side="right") - 1, 0, n - 2)
    t = (x - r_model[j]) / (r_model[j + 1] - r_model[j])
    W[np.arange(x.size), j] = 1.0 - t
    W[np.arange(x.size), j + 1] = t
    return W


def interpolation_matrix_2d(r_model, z_model, r_data, z_data) -> np.ndarray:
    """``W`` (m, nr nz) with ``W @ f.ravel()`` the bilinear interpolant of the field
    ``f (nr, nz)`` (values at ``r_model x z_model``, row-major) at the points
    ``(r_data, z_data)``, constant beyond the end points in each direction."""
    Wr = interpolation_matrix(r_model, r_data)  # (m, nr)
    Wz = interpolation_matrix(z_model, z_data)  # (m, nz)
    return (Wr[:, :, None] * Wz[:, None, :]).reshape(len(Wr), -1)


def model_matrix(model, data: MeasuredProfile) -> np.ndarray:
    """The matrix from the model output to the measured rows: the linear interpolation of the
    (depth-averaged) profile in r, or, with ``z_over_d``, the bilinear one of the 2D field."""
    r = np.asarray(model.grid.centres[1:-1], dtype=float)
    if data.z_over_d is None:
        return interpolation_matrix(r, data.r_over_d)
    return interpolation_matrix_2d(r, np.asarray(model.z_centres[1:-1], dtype=float),
                                   data.r_over_d, data.z_over_d)


def check_against_scene(data: MeasuredProfile, scene, source="measured") -> None:
    """Raise ``ValueError`` naming the column when ``r_over_d`` lies outside the bump planes
    of ``scene``, or ``z_over_d`` is given for a 1D scene or lies outside [0, depth]."""
    lo, hi = scene.bump_planes
    r = np.asarray(data.r_over_d)
    if r.min() < lo or r.max() > hi:
        bad = float(r[np.argmax((r < lo) | (r > hi))])
        raise ValueError(f"{source}: column r_over_d must lie between the bump planes "
                         f"[{lo:g}, {hi:g}] of scene {scene.name} (row value {bad:g} lies "
                         f"outside the cell)")
    if data.z_over_d is None:
        return
    if scene.geometry.dimensions != 2:
        raise ValueError(f"{source}: column z_over_d (point values in depth) needs a 2D scene "
                         f"(geometry.dimensions=2); scene {scene.name} is 1D")
    z, depth = np.asarray(data.z_over_d), float(scene.geometry.depth)
    if z.min() < 0.0 or z.max() > depth:
        bad = float(z[np.argmax((z < 0.0) | (z > depth))])
        raise ValueError(f"{source}: column z_over_d must lie within the depth [0, {depth:g}] "
                         f"of scene {scene.name} (geometry.depth; row value {bad:g} lies "
                         f"outside)")


def synthesize(model, params, noise_rel: float, seed: int, *, noise_abs: float = 0.0,
               label: str = "", truth: dict | None = None,
               backend=forward.COUETTE, evaluation=None) -> MeasuredProfile:
    r"""Simulated measurement of the profile at the cell centres.

    :math:`\sigma_i = \mathrm{noise\_rel}\,y_i + \mathrm{noise\_abs}` and
    :math:`\tilde y_i = y_i + \sigma_i\,\xi_i`, :math:`\xi_i \sim N(0, 1)` independent
    (``numpy.random.default_rng(seed)``), with :math:`y` the converged model profile
    (``evaluation``: an :class:`inference.forward.Evaluation` of ``params`` already solved,
    else solved here). ``label`` and ``truth`` go into the ``# SIMULATED DATA`` comment block.
    """
    if not (noise_rel >= 0 and noise_abs >= 0 and noise_rel + noise_abs > 0):
        raise ValueError("noise: noise_rel and noise_abs must be >= 0, not both 0")
    ev = forward.evaluate(model, params, backend=backend) if evaluation is None else evaluation
    if not bool(ev.ok):
        raise RuntimeError("synthesize: the steady solve did not converge")
    r = np.asarray(backend.observables(model, params, ev.Y, ev.z)["r_over_d"])
    y = ev.y
    sigma = noise_rel * y + noise_abs
    rng = np.random.default_rng(int(seed))
    noisy = y + sigma * rng.standard_normal(y.shape)
    comments = [
        "SIMULATED DATA - not a measurement: generated by gasgrain synth",
        f"scene: {label}" if label else "scene: (python)",
        f"noise model: sigma = {noise_rel:g} * sqrtT_true + {noise_abs:g}; seed {int(seed)}",
    ]
    if truth:
        comments.append("true parameters: " + ", ".join(f"{k}={v:.10g}"
                                                      for k, v in truth.items()))
    return MeasuredProfile(r, noisy, sigma, comments)
