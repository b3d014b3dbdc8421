"""Issue 13, class 3: a non-finite number never reaches a file.

An empty g(r) bin has g = 0 and no potential (empty W_over_theta and F fields); huge or tiny
windows give the same finite g; velocities beyond the speed of light are a unit error (exit 2);
undefined statistics are null; a non-finite result that slips through is caught at the commit
(exit 3, one line naming the file and column, nothing written). In-process, about 10 s (the
elastic shear case compiles one small JAX solve); one subprocess.
"""

import numpy as np

from _harden import (assert_files_finite, assert_nothing_left, assert_one_line, run_main,
                     run_subprocess, snapshot)


def _points(path, n=400, size=20.0, seed=0):
    xy = np.random.default_rng(seed).uniform(0, size, size=(n, 2))
    path.write_text("x,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in xy) + "\n")
    return path


def _rows(path):
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return lines[0].split(","), [ln.split(",") for ln in lines[1:]]


def test_rdf_empty_bins_and_any_window(tmp_path):
    pts = _points(tmp_path / "p.csv", n=300, size=40.0)
    out = tmp_path / "o1"
    rc, _, err = run_main(["riser", "rdf", pts, "--width", "40", "--height", "40", "--dr",
                           "0.05", "--r-max", "5", "--temperature", "1", "--out", out])
    assert rc == 0, err
    assert_files_finite(out)
    header, rows = _rows(out / "rdf.csv")
    assert header == ["r", "g", "W_over_theta", "F"]
    g = np.array([float(r[1]) for r in rows])
    empty = [r for r in rows if float(r[1]) == 0.0]
    assert empty and all(r[2] == "" for r in empty)  # g = 0: no potential of mean force
    assert all(r[2] != "" for r in rows if float(r[1]) > 0)
    assert np.all(np.isfinite(g))
    # the same points in a window of 1e300 or 1e-300: the same g
    gs = {}
    for scale in (1e300, 1e-300):
        p = tmp_path / f"p{scale:g}.csv"
        xy = np.loadtxt(pts, delimiter=",", skiprows=1) * (scale / 40.0)
        p.write_text("x,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in xy) + "\n")
        o = tmp_path / f"o{scale:g}"
        rc, _, err = run_main(["riser", "rdf", p, "--width", f"{scale!r}", "--height",
                               f"{scale!r}", "--out", o])
        assert rc == 0 and "Traceback" not in err and "Warning" not in err, err
        assert_files_finite(o)
        gs[scale] = np.array([float(r[1]) for r in _rows(o / "rdf.csv")[1]])
    np.testing.assert_allclose(gs[1e300], gs[1e-300], rtol=1e-9)


def test_temperature_limits(tmp_path):
    fast = tmp_path / "fast.csv"
    v = np.random.default_rng(2).normal(size=(20, 2)) * 1e200
    fast.write_text("v_theta,v_z\n" + "\n".join(f"{a},{b}" for a, b in v) + "\n")
    flat = tmp_path / "flat.csv"
    flat.write_text("v_theta,v_z\n1,2\n2,2\n3,2\n")
    before = snapshot(tmp_path)
    rc, _, err = run_main(["riser", "temperature", fast, "--out", tmp_path / "o"])
    assert_one_line(rc, err, 2, "fast.csv", "v_theta", "speed of light")
    assert_nothing_left(tmp_path, before)
    out = tmp_path / "flat_out"
    rc, _, err = run_main(["riser", "temperature", flat, "--bootstrap", "0", "--out", out])
    assert rc == 0, err
    assert_files_finite(out)
    text = (out / "temperature.json").read_text()
    assert '"theta_stderr": null' in text and '"anisotropy": null' in text


def test_nonfinite_result_is_exit_3_and_writes_nothing(tmp_path, monkeypatch):
    from gasgrain.riser import rdf

    real = rdf.radial_distribution

    def broken(*a, **k):
        res = real(*a, **k)
        g = res.g.copy()
        g[3] = np.nan
        return type(res)(**{**res.__dict__, "g": g})

    monkeypatch.setattr(rdf, "radial_distribution", broken)
    pts = _points(tmp_path / "p.csv")
    before = snapshot(tmp_path)
    rc, _, err = run_main(["riser", "rdf", pts, "--width", "20", "--height", "20", "--out",
                           tmp_path / "new" / "o"])
    assert_one_line(rc, err, 3, "rdf.csv", "column g", "nan")
    assert_nothing_left(tmp_path, before)


def test_elastic_dry_shear_has_no_value_not_inf(tmp_path):
    out = tmp_path / "o"
    rc, _, err = run_main(["shear", "--nu", "0.2", "--e", "1", "--stokes", "inf", "10",
                           "--out", out])
    assert rc == 0, err
    assert_files_finite(out)
    header, rows = _rows(out / "shear.csv")
    dry = [r for r in rows if r[header.index("stokes")] == "inf"][0]
    assert dry[header.index("T_over_dgamma2")] == ""  # no steady state: T grows without bound


def test_subprocess_rdf_has_no_warnings(tmp_path):
    pts = _points(tmp_path / "p.csv", size=1e300)
    rc, out, err = run_subprocess(["riser", "rdf", pts, "--width", "1e300", "--height", "1e300",
                                   "--out", tmp_path / "o"], cwd=tmp_path, timeout=120)
    assert rc == 0, err
    # uniform points: the one stderr line is the missing contact peak, no numpy warning
    assert [ln.split(":")[1:3] for ln in err.splitlines()] == [
        [" warning", " no contact peak resolved"]], err
    assert_files_finite(tmp_path / "o")


def test_eos_data_that_would_overflow_is_an_input_error(tmp_path):
    bad = tmp_path / "eos.csv"
    bad.write_text("eps,theta,P\n0.01,1e-300,1e300\n0.02,1,20\n0.03,1,30\n0.04,1,50\n")
    before = snapshot(tmp_path)
    rc, _, err = run_main(["riser", "eos", "--data", bad, "--out", tmp_path / "o"])
    assert_one_line(rc, err, 2, "--data", "eos.csv", "row 1", "P/(rho_s eps theta)")
    assert_nothing_left(tmp_path, before)
