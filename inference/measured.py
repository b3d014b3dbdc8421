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


__all__ = ["COLUMNS", "Z_COLUMN", "MeasuredProfile", "read_profile_csv", "write_profile_csv",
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
    missing column is a ``ValueError`` naming the file)."""
    names, _ = header_index(path, header, tuple(required))
    pos = {name: j for j, name in enumerate(names)}
    return {c: pos[c] for c in (*required, *optional) if c in pos}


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
    count that differs from the header, a cell that is not a finite number, a sigma that is
    not > 0 or so small against the value that a fit's residuals would overflow.
    """
    path = Path(path)
    comments, header, rows = _read_table(path)
    if header is None or not rows:
        raise ValueError(f"{path}: no data rows (needs a header {','.join(COLUMNS)} and "
                         f"at least one row)")
    index = _column_index(path, header, COLUMNS, OPTIONAL_COLUMNS)
    cols = _parse_rows(path, header, rows, index)
    y, sigma = cols["sqrtT_over_dU"], cols["sigma"]
    lines = [k for k, _ in rows]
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


def write_profile_csv(path, data: MeasuredProfile) -> None:
    """Write ``data`` in the measured-profile format (its comments first, ``%.10g``)."""
    head = "".join(f"# {c}\n" for c in data.comments)
    cols, body = COLUMNS, [data.r_over_d, data.sqrtT_over_dU, data.sigma]
    if data.z_over_d is not None:
        cols, body = cols + (Z_COLUMN,), body + [data.z_over_d]
    body = np.column_stack(body)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(head + ",".join(cols) + "\n")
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
               backend=forward.COUETTE) -> MeasuredProfile:
    r"""Simulated measurement of the profile at the cell centres.

    :math:`\sigma_i = \mathrm{noise\_rel}\,y_i + \mathrm{noise\_abs}` and
    :math:`\tilde y_i = y_i + \sigma_i\,\xi_i`, :math:`\xi_i \sim N(0, 1)` independent
    (``numpy.random.default_rng(seed)``), with :math:`y` the converged model profile.
    ``label`` and ``truth`` go into the ``# SIMULATED DATA`` comment block.
    """
    if not (noise_rel >= 0 and noise_abs >= 0 and noise_rel + noise_abs > 0):
        raise ValueError("noise: noise_rel and noise_abs must be >= 0, not both 0")
    ev = forward.evaluate(model, params, backend=backend)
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
