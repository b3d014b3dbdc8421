"""P2 tables: transcription consistency checks that do not use our own outputs."""

import numpy as np
import pytest

from gasgrain.riser import data


def test_tables_load_with_expected_shapes():
    assert data.load_table1a()["fraction"].size == 11
    assert data.load_table1b()["fraction"].size == 7
    assert data.load_table2()["St"].size == 3
    assert data.load_table3()["P_s"].size == 26
    t4 = data.load_table4()
    assert t4["theta"].size == 8
    assert t4["no_downflow"].tolist() == [False, False, False, True, False, True, False, False]


def test_table2_identities():
    """Table 2 is internally consistent: N_Bagnold = 18 St, one rho_s, one rho_g, R = d g/(4 sqrt θ)."""
    t = data.load_table2()
    np.testing.assert_allclose(t["N_Bagnold"], 18 * t["St"], rtol=2e-3)
    rho_s = data.rho_s_from_table2()
    np.testing.assert_allclose(rho_s, 1768.0, rtol=1e-3)
    rho_g = t["Re_particle"] * data.MU_G / (t["U_g"] * data.D_P)
    np.testing.assert_allclose(rho_g, 1.2856, rtol=1e-3)
    R = data.D_P * t["gamma"] / (4 * np.sqrt(t["theta"]))
    np.testing.assert_allclose(R, t["R"], atol=5e-4)


def test_size_distributions():
    assert data.mean_diameter(data.load_table1b()) == pytest.approx(73.0e-6, rel=0.01)
    a = data.load_table1a()
    assert np.all(a["d_low"][1:] == a["d_high"][:-1])  # contiguous classes after the hyphen fix


def test_eos_dataset_joins_five_runs():
    ds = data.eos_dataset()
    assert ds["row3"].tolist() == [6, 7, 12, 8, 9]
    assert ds["no4"].tolist() == [1, 2, 7, 3, 8]
    # P2 Eq. 14: near-ideal in the dilute regime (within the 20.56 % error of Appendix B)
    assert np.all(np.abs(ds["compressibility"][:3] - 1) < 0.2056)


def test_loader_rejects_bad_files(tmp_path):
    src = data.table_path("table3").read_text().splitlines()
    (tmp_path / f"{data.SOURCE}_table3.csv").write_text("\n".join(src[:-1]) + "\n")
    with pytest.raises(ValueError, match="26"):
        data.load_table3(tmp_path)
    bad = [src[0].replace("[Pa]", "[kPa]")] + src[1:]
    (tmp_path / f"{data.SOURCE}_table3.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(ValueError, match="P_s"):
        data.load_table3(tmp_path)
    bad = src[:3] + [src[3].replace("0.00867", "nan")] + src[4:]
    (tmp_path / f"{data.SOURCE}_table3.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(ValueError, match="eps_s"):
        data.load_table3(tmp_path)
