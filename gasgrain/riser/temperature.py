"""Granular temperature from particle-velocity samples (P2 Eqs. 1–2).

P2 measured two velocity components in the riser with a CCD camera: tangential (θ-direction)
and vertical (z). The component variances are the population variances (P2 Eq. 1, 1/N)

    σ_i² = N⁻¹ Σ_n (v_{i,n} − v̄_i)²,

and the granular temperature (one third of the trace of the fluctuation tensor) is

    θ = (σ_θ² + σ_r² + σ_z²)/3 = (2/3) σ_θ² + (1/3) σ_z²      (P2 Eq. 2)

when the unmeasured radial variance is *assumed* equal to the tangential one (σ_r = σ_θ, P2's
argument: the flow is mainly along z). Table 4 of P2 is computed this way. When radial samples
are supplied, the full three-component form is used and no assumption is made; the result says
which (``assumption``). Units: velocities in m/s, θ in m²/s².

The bootstrap standard error resamples the velocity *vectors* (rows) with replacement, so the
correlation between components is kept; it is a numpy computation (data analysis, not traced).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import jax.numpy as jnp
import numpy as np

from ..csvio import read_columns

#: Bound on any velocity sample, m/s: faster is a unit error (and would overflow θ).
SPEED_OF_LIGHT = 299_792_458.0

ASSUME_R_EQ_THETA = "sigma_r = sigma_theta (P2 Eq. 2; radial velocity not measured)"
MEASURED_R = "none: sigma_r from radial samples"


def temperature_from_sigmas(sigma_theta, sigma_z, sigma_r=None):
    """θ from component standard deviations, m²/s² (P2 Eq. 2).

    Parameters
    ----------
    sigma_theta, sigma_z : array_like
        Standard deviations of the tangential and vertical velocity, m/s (≥ 0).
    sigma_r : array_like, optional
        Radial standard deviation, m/s. ``None`` applies P2's assumption σ_r = σ_θ,
        θ = (2/3)σ_θ² + (1/3)σ_z².

    Returns
    -------
    jax.Array
        θ = (σ_θ² + σ_r² + σ_z²)/3, broadcast over the inputs.

    Examples
    --------
    >>> float(temperature_from_sigmas(0.2333, 2.5874))  # P2 Table 4, run 3: 2.27
    2.267...
    """
    st, sz = jnp.asarray(sigma_theta), jnp.asarray(sigma_z)
    sr = st if sigma_r is None else jnp.asarray(sigma_r)
    return (st**2 + sr**2 + sz**2) / 3.0


#: What each field of :meth:`TemperatureEstimate.to_dict` holds (written into
#: ``temperature.json``). ``theta`` is the granular temperature only; the velocity
#: components are named by their CSV columns (``v_theta`` is the tangential component).
QUANTITIES = {
    "theta": "granular temperature (sigma_v_theta^2 + sigma_v_r^2 + sigma_v_z^2)/3 (P2 Eq. 2), "
             "m2/s2",
    "theta_stderr": "bootstrap standard error of theta (rows resampled), m2/s2",
    "mean": "mean of each velocity component: v_theta tangential, v_z vertical, v_r radial, m/s",
    "sigma": "population standard deviation of each velocity component (P2 Eq. 1), m/s",
    "anisotropy": "sigma of v_theta / sigma of v_z, dimensionless",
}


@dataclass(frozen=True)
class TemperatureEstimate:
    """Result of :func:`granular_temperature` (SI units; velocities m/s, θ m²/s²).

    ``mean`` and ``sigma`` are keyed by velocity component, ``"v_theta"`` (tangential),
    ``"v_z"`` (vertical) and, when measured, ``"v_r"`` (radial); ``theta`` is the granular
    temperature (:data:`QUANTITIES`).
    """

    n_samples: int
    mean: dict  # component (v_theta, v_z, v_r) -> mean velocity, m/s
    sigma: dict  # component -> population standard deviation (P2 Eq. 1), m/s
    theta: float  # granular temperature, m^2/s^2
    theta_stderr: float  # bootstrap standard error of theta
    anisotropy: float  # sigma v_theta / sigma v_z (P2: about 0.1 in the riser)
    assumption: str
    n_bootstrap: int

    def to_dict(self) -> dict:
        """Plain dict; a value that is not defined is ``None`` (``theta_stderr`` without
        bootstrap resamples, ``anisotropy`` when σ_z = 0), never NaN or inf."""
        d = asdict(self)
        for k in ("theta_stderr", "anisotropy"):
            if not np.isfinite(d[k]):
                d[k] = None
        return d


def _theta_rows(vt, vz, vr):
    """θ for each resample: arrays of shape (B, N) → (B,), population variances."""
    var = lambda v: np.var(v, axis=-1)  # noqa: E731  (1/N, P2 Eq. 1)
    st2, sz2 = var(vt), var(vz)
    sr2 = st2 if vr is None else var(vr)
    return (st2 + sr2 + sz2) / 3.0


def granular_temperature(
    v_theta, v_z, v_r=None, *, n_bootstrap: int = 1000, seed: int = 0
) -> TemperatureEstimate:
    """Granular temperature, component statistics and a bootstrap standard error.

    Parameters
    ----------
    v_theta, v_z : array_like, shape (N,)
        Tangential and vertical velocity samples of the same N particles, m/s.
    v_r : array_like, shape (N,), optional
        Radial samples; without them σ_r = σ_θ is assumed (P2 Eq. 2).
    n_bootstrap : int
        Number of bootstrap resamples of the rows (0 skips the standard error: NaN).
    seed : int
        Seed of the numpy generator used for resampling.

    Raises
    ------
    ValueError
        Fewer than 2 samples, components of different length, or non-finite values.
    """
    comps = {"v_theta": v_theta, "v_z": v_z} | ({} if v_r is None else {"v_r": v_r})
    arrs = {k: np.asarray(v, dtype=float).ravel() for k, v in comps.items()}
    n = {len(a) for a in arrs.values()}
    if len(n) != 1:
        raise ValueError(f"velocity components have different lengths {sorted(n)}")
    (n,) = n
    if n < 2:
        raise ValueError(f"{n} velocity samples; at least 2 are needed")
    for k, a in arrs.items():
        if not np.all(np.isfinite(a)):
            raise ValueError(f"velocity component {k} contains NaN or inf")
        if np.max(np.abs(a)) > SPEED_OF_LIGHT:
            raise ValueError(f"velocity component {k} reaches {np.max(np.abs(a)):.3g} m/s, "
                             "beyond the speed of light: check the unit (m/s or [cm/s])")
    sig = {k: float(np.std(a)) for k, a in arrs.items()}
    theta = float(_theta_rows(arrs["v_theta"], arrs["v_z"], arrs.get("v_r")))
    se = float("nan")
    if n_bootstrap > 0:
        rng = np.random.default_rng(seed)
        thetas = []
        for start in range(0, n_bootstrap, 200):  # chunks bound the memory at 200 N
            idx = rng.integers(0, n, size=(min(200, n_bootstrap - start), n))
            vr = arrs["v_r"][idx] if "v_r" in arrs else None
            thetas.append(_theta_rows(arrs["v_theta"][idx], arrs["v_z"][idx], vr))
        se = float(np.std(np.concatenate(thetas), ddof=1))
    return TemperatureEstimate(
        n_samples=n,
        mean={k: float(np.mean(a)) for k, a in arrs.items()},
        sigma=sig,
        theta=theta,
        theta_stderr=se,
        anisotropy=sig["v_theta"] / sig["v_z"] if sig["v_z"] > 0 else float("inf"),
        assumption=MEASURED_R if "v_r" in arrs else ASSUME_R_EQ_THETA,
        n_bootstrap=int(n_bootstrap),
    )


def read_velocity_samples(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a CSV of velocity samples: columns ``v_theta, v_z`` (optional ``v_r``), m/s.

    Header cells may carry a unit in brackets; ``[m/s]`` and ``[cm/s]`` are understood (cm/s is
    converted), no unit means m/s. Raises :class:`ValueError` naming the file and column.
    """
    cols, units = read_columns(path, ("v_theta", "v_z"), ("v_r",), min_rows=2)
    scale = {"": 1.0, "m/s": 1.0, "cm/s": 1e-2}
    out = {}
    for k, v in cols.items():
        if units[k] not in scale:
            raise ValueError(f"{path}: column {k} has unit [{units[k]}]; use m/s or cm/s")
        out[k] = v * scale[units[k]]
    return out
