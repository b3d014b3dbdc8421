"""Granular temperature (P2 Eqs. 1-2) against Table 4 and sampling theory."""

import numpy as np
import pytest

from gasgrain.riser import data
from gasgrain.riser.temperature import (
    ASSUME_R_EQ_THETA, granular_temperature, read_velocity_samples, temperature_from_sigmas)


def test_table4_sigmas_reproduce_theta_column():
    t = data.load_table4()
    theta = np.asarray(temperature_from_sigmas(t["sigma_theta"], t["sigma_z"]))
    # printed to 0.01 m2/s2; runs 1, 2, 6 are one unit off in the last digit (data/README.md)
    np.testing.assert_allclose(theta, t["theta"], atol=0.0101)
    # an isotropic two-component average, (σθ² + σz²)/2, does not reproduce the column
    wrong = (t["sigma_theta"] ** 2 + t["sigma_z"] ** 2) / 2
    assert np.max(np.abs(wrong - t["theta"])) > 0.5


def _samples_with_sigmas(st, sz, n, rng):
    """Samples whose population std equals st, sz exactly."""
    out = []
    for s in (st, sz):
        v = rng.standard_normal(n)
        v = (v - v.mean()) / v.std()
        out.append(0.3 + s * v)
    return out


def test_samples_reproduce_table4():
    t = data.load_table4()
    rng = np.random.default_rng(0)
    for st, sz, th in zip(t["sigma_theta"], t["sigma_z"], t["theta"]):
        vt, vz = _samples_with_sigmas(st, sz, 261, rng)  # 261: P2 Fig. B4 sample size
        est = granular_temperature(vt, vz, n_bootstrap=0)
        assert est.theta == pytest.approx(th, abs=0.0101)
        assert est.assumption == ASSUME_R_EQ_THETA
        assert est.anisotropy == pytest.approx(st / sz)


def test_three_components_when_radial_given():
    rng = np.random.default_rng(1)
    vt, vz, vr = rng.normal(0, [[0.1], [1.0], [0.5]], size=(3, 500))
    est = granular_temperature(vt, vz, vr, n_bootstrap=0)
    assert est.theta == pytest.approx((vt.var() + vz.var() + vr.var()) / 3)
    assert "radial" in est.assumption


def test_bootstrap_stderr_matches_gaussian_theory():
    """Var(s²) = 2σ⁴/N for Gaussian samples → SE(θ) = √((2/3)² 2σθ⁴ + (1/3)² 2σz⁴)/√N."""
    rng = np.random.default_rng(2)
    n, st, sz = 2000, 0.2, 2.0
    vt, vz = rng.normal(0, st, n), rng.normal(0, sz, n)
    est = granular_temperature(vt, vz, n_bootstrap=1000, seed=3)
    theory = np.sqrt((2 / 3) ** 2 * 2 * st**4 + (1 / 3) ** 2 * 2 * sz**4) / np.sqrt(n)
    assert est.theta_stderr == pytest.approx(theory, rel=0.15)


def test_bad_inputs():
    with pytest.raises(ValueError, match="lengths"):
        granular_temperature([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="v_z"):
        granular_temperature([1, 2, 3], [1, np.nan, 2])
    with pytest.raises(ValueError, match="at least 2"):
        granular_temperature([1.0], [2.0])


def test_csv_units(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("v_theta [cm/s],v_z [cm/s]\n10,100\n-10,-100\n")
    s = read_velocity_samples(p)
    np.testing.assert_allclose(s["v_z"], [1.0, -1.0])
    p.write_text("v_theta [km/h],v_z\n1,1\n2,2\n")
    with pytest.raises(ValueError, match="v_theta"):
        read_velocity_samples(p)
