"""Radial distribution function from particle centres in a rectangular image window.

P2 (Eq. 3) counts, around each particle, the ΔN neighbours in a ring
[r, r + Δr] and divides by the ideal-gas expectation, ΔN = 2π r (N/AREA) g(r) Δr. Rings that
cross the edge of the image lose neighbours (P2's "termination effect", removed there by the
method of Yoshida et al. 1990), so a plain count underestimates g by the fraction of the ring
outside the window: about 30 % at a quarter of a square window. Three estimators are offered:

``"translation"`` (default)
    Ohser–Stoyan translation correction (Ohser 1983; Stoyan & Stoyan 1994, §15.3): each ordered
    pair (i, j) with separation h = x_j − x_i is weighted by A/|W ∩ W_h|, which for the window
    [0, W] × [0, H] is A/((W − |h_x|)(H − |h_y|)). Then

        g(r_k) = A / (N (N − 1)) · Σ_{i≠j, |h|∈bin k} A/((W−|h_x|)(H−|h_y|)) / (π(r_{k+1}² − r_k²)),

    which is exactly unbiased (E g = 1) for N independent uniform points. All N centres are used.
``"inner"``
    Border (minus-sampling) method, closest to P2's "inner circle": only centres at least
    r_max from every edge are reference particles, so their rings lie inside the window;
    g(r_k) = A Σ_ref ΔN_i / (N_ref (N − 1) π(r_{k+1}² − r_k²)). P2 asks for ≥ 300 reference
    particles; the rule is applied to N_ref here.
``"naive"``
    No edge correction (P2 Eq. 3 as written). For comparison and tests only.

The ≥ 300-particle rule of P2 is applied to the number of centres that serve as references
(N for "translation" and "naive", N_ref for "inner"). Pair counting is vectorised numpy over
row blocks of the upper triangle, O(N²) time and O(block · N) memory (N of a few thousand
takes well under a second). Lengths are in any unit, the same for points, window and Δr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_PARTICLES = 300  # P2: the inner region must contain no fewer than 300 particles
METHODS = ("translation", "inner", "naive")

#: Size bounds relative to the window, so that every separation, ring area and weight stays a
#: normal float64 for any finite window (1e-300 ... 1e300 alike): the largest aspect ratio,
#: the smallest r_max as a share of the shorter side, and the largest number of bins.
MAX_ASPECT = 1e6
MIN_R_MAX_SHARE = 1e-6
MAX_BINS = 100_000


@dataclass(frozen=True)
class RDFResult:
    """g(r) on bins; ``r`` are bin centres, ``edges`` the bin edges (length unit of the input)."""

    r: np.ndarray
    g: np.ndarray
    g_stderr: np.ndarray  # Poisson estimate g/√(pairs in bin); inf where the bin is empty
    edges: np.ndarray
    pairs: np.ndarray  # unordered pairs (translation, naive) or ordered counts (inner) per bin
    n_particles: int
    n_reference: int
    method: str
    width: float
    height: float


def validate_points(x, y, width, height, *, min_particles=MIN_PARTICLES):
    """Check centres against the window; return float arrays. Raises ValueError with the field."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y have different lengths ({x.size}, {y.size})")
    if not (np.isfinite(width) and width > 0 and np.isfinite(height) and height > 0):
        raise ValueError(f"window width={width}, height={height}: both must be finite and > 0")
    for name, v in (("x", x), ("y", y)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"column {name} contains NaN or inf")
    outside = (x < 0) | (x > width) | (y < 0) | (y > height)
    if np.any(outside):
        i = int(np.argmax(outside))
        raise ValueError(
            f"point {i} (x={x[i]}, y={y[i]}) lies outside the window [0, {width}] x [0, {height}]"
        )
    if x.size < min_particles:
        raise ValueError(f"{x.size} particles; at least {min_particles} are needed (P2)")
    return x, y


def _pair_histogram(x, y, edges, width, height, weighted, block=512):
    """Unordered-pair histogram of distances (translation-weighted or not) and raw counts."""
    n = x.size
    r_max = edges[-1]
    hist = np.zeros(edges.size - 1)
    counts = np.zeros(edges.size - 1)
    for start in range(0, n - 1, block):
        stop = min(start + block, n - 1)
        i = np.arange(start, stop)
        dx = np.abs(x[start:stop, None] - x[None, :])
        dy = np.abs(y[start:stop, None] - y[None, :])
        mask = np.arange(n)[None, :] > i[:, None]  # upper triangle: j > i
        d2 = dx * dx + dy * dy
        mask &= d2 < r_max * r_max
        dist = np.sqrt(d2[mask])
        w = None
        if weighted:
            w = (width * height) / ((width - dx[mask]) * (height - dy[mask]))
        hist += np.histogram(dist, bins=edges, weights=w)[0]
        counts += np.histogram(dist, bins=edges)[0]
    return hist, counts


def _inner_counts(x, y, edges, ref):
    """Ordered neighbour counts around the reference centres (all other centres counted)."""
    r_max = edges[-1]
    counts = np.zeros(edges.size - 1)
    idx = np.flatnonzero(ref)
    for start in range(0, idx.size, 512):
        i = idx[start : start + 512]
        d2 = (x[i, None] - x[None, :]) ** 2 + (y[i, None] - y[None, :]) ** 2
        d2[np.arange(i.size), i] = np.inf  # drop self pairs
        dist = np.sqrt(d2[d2 < r_max * r_max])
        counts += np.histogram(dist, bins=edges)[0]
    return counts


def radial_distribution(
    x,
    y,
    width: float,
    height: float,
    *,
    dr: float | None = None,
    r_max: float | None = None,
    method: str = "translation",
    min_particles: int = MIN_PARTICLES,
) -> RDFResult:
    """Edge-corrected radial distribution g(r) of centres in [0, width] × [0, height].

    Parameters
    ----------
    x, y : array_like, shape (N,)
        Particle centres (length unit L), inside the window.
    width, height : float
        Window size, L.
    dr : float, optional
        Bin width, L (default r_max/100).
    r_max : float, optional
        Largest separation, L. Default: a quarter of the shorter side ("translation",
        "naive"); for "inner" it must stay below half the shorter side.
    method : {"translation", "inner", "naive"}
        Edge treatment (module docstring).
    min_particles : int
        P2's minimum number of reference centres (300).

    Returns
    -------
    RDFResult

    Raises
    ------
    ValueError
        Points outside the window, NaN, too few (reference) particles, bad dr or r_max.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    x, y = validate_points(x, y, width, height, min_particles=min_particles)
    short, long_ = sorted((float(width), float(height)))
    if long_ / short > MAX_ASPECT:
        raise ValueError(f"window {width:g} x {height:g}: aspect ratio {long_ / short:.3g} "
                         f"exceeds {MAX_ASPECT:g}")
    r_max = 0.25 * short if r_max is None else float(r_max)
    limit = 0.5 * short if method == "inner" else short
    if not (np.isfinite(r_max) and MIN_R_MAX_SHARE * short <= r_max < limit):
        raise ValueError(f"r_max={r_max:g} must lie in [{MIN_R_MAX_SHARE * short:g}, {limit:g}) "
                         f"for method {method!r}")
    dr = r_max / 100 if dr is None else float(dr)
    if not (np.isfinite(dr) and r_max / MAX_BINS <= dr <= r_max):
        raise ValueError(f"dr={dr:g} must lie in [r_max/{MAX_BINS}, r_max] = "
                         f"[{r_max / MAX_BINS:g}, {r_max:g}]")
    nbins = max(int(np.floor(r_max / dr + 1e-9)), 1)
    # g is scale free: count in units of the longer side L, so that squared separations and
    # the window area stay finite for any finite window (1e-300 ... 1e300 alike)
    scale = float(max(width, height))
    xs, ys, ws, hs, rs = x / scale, y / scale, width / scale, height / scale, r_max / scale
    edges_s = (dr / scale) * np.arange(nbins + 1)
    ring = np.pi * (edges_s[1:] ** 2 - edges_s[:-1] ** 2)
    area = ws * hs
    n = x.size
    if method == "inner":
        ref = (xs >= rs) & (xs <= ws - rs) & (ys >= rs) & (ys <= hs - rs)
        n_ref = int(ref.sum())
        if n_ref < min_particles:
            raise ValueError(
                f"{n_ref} particles in the inner region (at least r_max={r_max} from the edges); "
                f"at least {min_particles} are needed (P2)"
            )
        counts = _inner_counts(xs, ys, edges_s, ref)
        g = area * counts / (n_ref * (n - 1) * ring)
        pairs = counts
    else:
        n_ref = n
        hist, pairs = _pair_histogram(xs, ys, edges_s, ws, hs, method == "translation")
        g = 2.0 * area * hist / (n * (n - 1) * ring)
    with np.errstate(divide="ignore", invalid="ignore"):
        stderr = np.where(pairs > 0, g / np.sqrt(pairs), np.inf)
    edges = edges_s * scale
    return RDFResult(
        r=0.5 * (edges[1:] + edges[:-1]), g=g, g_stderr=stderr, edges=edges, pairs=pairs,
        n_particles=n, n_reference=n_ref, method=method, width=float(width), height=float(height),
    )


def contact_peak(r, g, d_mean: float | None = None, window=(0.5, 1.5)):
    """g at contact from the first peak: ``(r_peak, g_peak, index)``.

    With a mean diameter (polydisperse sample, P2: "g0 at r = d (mean particle diameter)"), the
    peak is the largest g with r in [window[0]·d, window[1]·d]; P2 notes g is non-zero below d
    because of the size distribution. Without one, the first peak is found as the first bin
    whose excess g − 1 reaches half the largest excess, followed uphill to its local maximum
    (so a lattice gives its spacing, not a taller later shell).
    """
    r, g = np.asarray(r, float), np.asarray(g, float)
    if d_mean is not None:
        sel = (r >= window[0] * d_mean) & (r <= window[1] * d_mean)
        if not sel.any():
            raise ValueError(f"no bins between {window[0]}·d and {window[1]}·d (d={d_mean})")
        k = int(np.argmax(np.where(sel, g, -np.inf)))
        return float(r[k]), float(g[k]), k
    excess = g - 1.0
    top = float(np.max(excess))
    if not top > 0:  # no peak at all: report the maximum
        k = int(np.argmax(g))
        return float(r[k]), float(g[k]), k
    k = int(np.flatnonzero(excess >= 0.5 * top)[0])
    while k + 1 < g.size and g[k + 1] > g[k]:
        k += 1
    return float(r[k]), float(g[k]), k


def first_minimum_after(r, g, k_peak: int):
    """r0, g(r0): the first local minimum of g after the contact peak (the maximum of W/θ,
    P2's "structural energy barrier" W(r0)). Falls back to the global minimum beyond the peak."""
    r, g = np.asarray(r, float), np.asarray(g, float)
    for k in range(k_peak + 1, g.size - 1):
        if g[k] <= g[k - 1] and g[k] < g[k + 1]:
            return float(r[k]), float(g[k]), k
    k = k_peak + 1 + int(np.argmin(g[k_peak + 1 :])) if k_peak + 1 < g.size else k_peak
    return float(r[k]), float(g[k]), k
