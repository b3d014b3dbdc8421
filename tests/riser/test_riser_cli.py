"""`gasgrain riser ...` in-process: outputs, exit codes, one-line errors, nothing left on error."""

import json

import numpy as np
import pytest

from gasgrain.cli.main import main


def _points(tmp_path, n=600, extra="", seed=0, diameter=False):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 5.0, n), rng.uniform(0, 20.0, n)
    p = tmp_path / "points.csv"
    if diameter:
        rows = "\n".join(f"{a},{b},0.3" for a, b in zip(x, y))
        p.write_text("x,y,diameter\n" + rows + extra + "\n")
    else:
        p.write_text("x,y\n" + "\n".join(f"{a},{b}" for a, b in zip(x, y)) + extra + "\n")
    return p


def _fails(capsys, argv, field, out):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert field in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_rdf_outputs(tmp_path, capsys):
    out = tmp_path / "o"
    pts = _points(tmp_path, diameter=True)
    rc = main(["riser", "rdf", str(pts), "--width", "5", "--height", "20", "--dr", "0.05",
               "--temperature", "1.5", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_particles"] == 600
    assert {"r_contact", "g_contact"} <= set(summary)
    assert 0.15 <= summary["r_contact"] <= 0.45  # searched in [0.5 d, 1.5 d], d = 0.3
    data = np.genfromtxt(out / "rdf.csv", delimiter=",", names=True, skip_header=3)
    assert data.dtype.names == ("r", "g", "W_over_theta", "F")
    assert (out / "rdf.png").stat().st_size > 0


def test_rdf_without_temperature_has_two_columns(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["riser", "rdf", str(_points(tmp_path)), "--width", "5", "--height", "20",
                 "--out", str(out)]) == 0
    lines = (out / "rdf.csv").read_text().splitlines()
    assert [ln for ln in lines if not ln.startswith("#")][0] == "r,g"


def test_rdf_user_errors(tmp_path, capsys):
    out = tmp_path / "o"
    base = ["--width", "5", "--height", "20", "--out", str(out)]
    _fails(capsys, ["riser", "rdf", str(_points(tmp_path, n=200)), *base], "300", out)
    _fails(capsys, ["riser", "rdf", str(_points(tmp_path, extra="\n7.0,1.0")), *base],
           "outside the window", out)
    _fails(capsys, ["riser", "rdf", str(_points(tmp_path, extra="\nnan,1.0")), *base], "x", out)
    _fails(capsys, ["riser", "rdf", str(_points(tmp_path)), "--width", "-5", "--height", "20",
                    "--out", str(out)], "--width", out)
    _fails(capsys, ["riser", "rdf", str(_points(tmp_path)), *base, "--temperature", "0"],
           "--temperature", out)
    _fails(capsys, ["riser", "rdf", str(tmp_path / "missing.csv"), *base], "not found", out)
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    _fails(capsys, ["riser", "rdf", str(bad), *base], "x", out)


def test_temperature(tmp_path, capsys):
    rng = np.random.default_rng(0)
    s = tmp_path / "s.csv"
    vt, vz = rng.normal(0, 0.2, 400), rng.normal(-0.3, 2.0, 400)
    s.write_text("v_theta,v_z\n" + "\n".join(f"{a},{b}" for a, b in zip(vt, vz)) + "\n")
    out = tmp_path / "o"
    assert main(["riser", "temperature", str(s), "--bootstrap", "200", "--out", str(out)]) == 0
    res = json.loads((out / "temperature.json").read_text())
    assert res["theta"] == pytest.approx((2 / 3) * vt.var() + (1 / 3) * vz.var())
    assert res["theta_stderr"] > 0 and "sigma_r = sigma_theta" in res["assumption"]
    s.write_text("v_theta,v_z\n0.1,nan\n0.2,1.0\n")
    _fails(capsys, ["riser", "temperature", str(s), "--out", str(tmp_path / "p")], "v_z",
           tmp_path / "p")


def test_eos(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["riser", "eos", "--g0", "bagnold", "--out", str(out)]) == 0
    assert "gasgrain: warning: data reach only" in capsys.readouterr().err
    res = json.loads((out / "eos.json").read_text())
    for key in ("dilute_limit", "cohesive_share_025"):
        assert set(res[key]) == {"value", "stderr"}
    assert set(res["coefficients"]) == {"a", "b"}
    assert res["g0"] == "bagnold" and res["rho_s"] == 1768.0
    assert np.isfinite(res["chi2_per_dof"])
    assert (out / "fig13_temperature.png").exists() and (out / "fig14_eos.png").exists()
    _fails(capsys, ["riser", "eos", "--rho-s", "-3", "--out", str(tmp_path / "p")], "--rho-s",
           tmp_path / "p")
    bad = tmp_path / "d.csv"
    bad.write_text("eps,theta,P\n0.1,1.0,-5\n0.2,1.0,300\n0.3,1,400\n")
    _fails(capsys, ["riser", "eos", "--data", str(bad), "--out", str(tmp_path / "p")], "P",
           tmp_path / "p")
