"""``gasgrain synth | fit | sensitivity | figure fig3``: contracts, exit codes, no partial files.

Runs in-process on the shared cheap model of this folder (16 cells, bump friction off)."""

import json

import numpy as np
import pytest

from gasgrain.cli.main import main


SET = ["--set", "geometry.cells=16", "--set", "effects.bump_friction=false"]
DILUTE = SET + ["--set", "flow.nu_mean=0.05"]


@pytest.fixture(scope="module")
def synth_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    rc = main(["synth", "microgravity-cell-1d", *DILUTE, "--noise", "0.02", "--seed", "4",
               "--out", str(out)])
    assert rc == 0
    return out / "measured.csv"


def test_synth_writes_the_fit_format_labelled_simulated(synth_file):
    text = synth_file.read_text()
    assert text.startswith("# SIMULATED DATA")
    assert "r_over_d,sqrtT_over_dU,sigma" in text
    assert "# units: r_over_d [d], sqrtT_over_dU [dU], sigma [dU]" in text
    meta = json.loads(synth_file.with_suffix(".json").read_text())
    assert meta["simulated"] is True and meta["seed"] == 4
    assert meta["true_parameters"]["rdiss_scale"] == 1.0
    from inference.measured import read_profile_csv

    d = read_profile_csv(synth_file)
    assert len(d) == 16 and d.simulated
    # sigma = 0.02 * true profile, and the noisy values scatter around it by ~sigma
    assert np.all(d.sigma > 0)
    pull = (d.sqrtT_over_dU - d.sigma / 0.02) / d.sigma
    assert np.all(np.abs(pull) < 5) and 0.3 < np.std(pull) < 2.0


def test_fit_contract(synth_file, tmp_path, capsys):
    out = tmp_path / "fit"
    rc = main(["fit", "microgravity-cell-1d", str(synth_file), *DILUTE, "--param", "rdiss_scale",
               "--init", "rdiss_scale=1.5", "--profile", "rdiss_scale", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "fit.json").read_text())
    p = doc["params"]["rdiss_scale"]
    assert abs(p["value"] - 1.0) < 2 * p["stderr"]
    for key in ("correlation", "chi2_per_dof", "iterations", "converged"):
        assert key in doc
    assert doc["converged"] is True and doc["correlation"] == [[1.0]]
    lo, hi = doc["profile_likelihood"]["interval_68"]
    assert lo < p["value"] < hi
    assert doc["simulated_data"] is True
    assert (out / "fit.png").stat().st_size > 0
    lines = [ln for ln in (out / "fit.csv").read_text().splitlines() if not ln.startswith("#")]
    assert lines[0].split(",")[0] == "r_over_d"
    tab = np.loadtxt(lines[1:], delimiter=",")
    assert tab.shape == (16, 5)


def test_sensitivity_contract(tmp_path, capsys):
    out = tmp_path / "sens"
    rc = main(["sensitivity", "microgravity-cell-1d", *SET, "--param", "rdiss_scale",
               "--param", "e", "--sweep", "flow.nu_mean=0.1:0.3:3", "--check-fd",
               "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["params"] == ["rdiss_scale", "e"]
    assert s["sweep"]["key"] == "nu_mean" and len(s["sweep"]["values"]) == 3
    assert s["fd_max_rel_diff"] < 1e-5
    lines = [ln for ln in (out / "sensitivity.csv").read_text().splitlines()
             if not ln.startswith("#")]
    assert lines[0].split(",") == ["nu_mean", "r_over_d", "sqrtT_over_dU",
                                   "dlnsqrtT_dln_rdiss_scale", "dlnsqrtT_dln_e"]
    assert np.loadtxt(lines[1:], delimiter=",").shape == (48, 5)
    assert (out / "sensitivity.png").exists()


def test_figure_fig3(tmp_path, capsys):
    out = tmp_path / "fig3"
    # the dense 1D case jams (fig3 refuses it without --allow-packing)
    rc = main(["figure", "fig3", "--dimensions", "1", *SET, "--allow-packing", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert [c["nu_mean"] for c in s["cases"]] == [0.05, 0.4]
    assert s["g0"] == "torquato" and "torquato" in s["note"]
    for c in s["cases"]:
        assert c["max_abs_difference_resolved_vs_first_order"] < \
            0.25 * c["max_abs_relative_variation"]
    assert (out / "fig3.png").exists() and (out / "fig3.csv").exists()


BAD = [
    (["sensitivity", "microgravity-cell-1d", "--param", "bogus"], "bogus"),
    (["sensitivity", "microgravity-cell-1d"], "--param"),
    (["sensitivity", "microgravity-cell-1d", "--param", "e", "--sweep", "flow.stokes=1:2"],
     "--sweep"),
    (["sensitivity", "microgravity-cell-1d", "--param", "e", "--sweep", "flow.stokes=-1:2:3:log"],
     "--sweep"),
    (["sensitivity", "microgravity-cell-1d", "--param", "e", "--sweep", "material.e=0.5:1.2:3"],
     "e=1.2"),
    (["sensitivity", "microgravity-cell-1d", "--param", "e", "--sweep", "geometry.cells=8:16:2"],
     "geometry.cells"),
    (["sensitivity", "microgravity-cell-1d", "--set", "flow.stokes=inf", "--param", "rdiss_scale"],
     "rdiss_scale"),
    (["sensitivity", "microgravity-cell-1d", "--set", "material.e=2", "--param", "e"],
     "material.e"),
    (["fit", "microgravity-cell-1d", "MISSING.csv", "--param", "e"], "MISSING.csv"),
    (["synth", "microgravity-cell-1d", "--noise", "-0.1"], "--noise"),
    (["synth", "microgravity-cell-1d", "--noise", "11"], "--noise"),
    (["synth", "microgravity-cell-1d", "--noise", "0.1", "--seed", "-3"], "--seed"),
    (["figure", "fig3", "--delta", "1.5"], "--delta"),
    (["figure", "fig3", "--nu", "0.7"], "--nu"),
    (["figure", "fig4"], "fig4"),
]


@pytest.mark.parametrize("argv,field", BAD, ids=[f"bad{k}" for k in range(len(BAD))])
def test_user_errors_exit_2_name_the_field_and_write_nothing(argv, field, tmp_path, capsys,
                                                             monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = main(argv + ["--out", str(tmp_path / "o")] if "--out" not in argv else argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert field in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_fit_errors_on_bad_measured_file(tmp_path, capsys, synth_file):
    cases = {
        "sigma": "r_over_d,sqrtT_over_dU\n106,0.2\n107,0.2\n",
        "r_over_d must lie": "r_over_d,sqrtT_over_dU,sigma\n50,0.2,0.01\n107,0.2,0.01\n",
    }
    for k, (field, text) in enumerate(cases.items()):
        f = tmp_path / f"m{k}.csv"
        f.write_text(text)
        rc = main(["fit", "microgravity-cell-1d", str(f), "--param", "rdiss_scale",
                   "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert rc == 2 and field in err and "Traceback" not in err
    for extra, field in ((["--init", "e=1.5"], "e=1.5"), (["--profile", "e_w"], "--profile"),
                         (["--init", "stokes=3"], "--init")):
        rc = main(["fit", "microgravity-cell-1d", str(synth_file), "--param", "rdiss_scale",
                   "--param", "e", *extra, "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert rc == 2 and field in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()
