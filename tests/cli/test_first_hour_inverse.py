"""``gasgrain fit | synth | sensitivity``: one validity story, inputs before work, honest plots.

The dense 1D cell at 16 cells without bump friction (``microgravity-cell-1d``, nu_mean 0.40)
converges to a layer at the packing limit of its g0 (nu within 1 % of 0.64 at the outer wall);
the same cell at nu_mean 0.05 is dilute. Every run shares the compiled programs of that
model (nu_mean is a traced parameter), each command is run once per module.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _harden import run_main

ROOT = Path(__file__).resolve().parents[2]
SET = ["--set", "geometry.cells=16", "--set", "effects.bump_friction=false"]
DILUTE = SET + ["--set", "flow.nu_mean=0.05"]
PROVENANCE = ("gasgrain_version", "jax_version", "command_line", "date", "resolved_scene")


def _files(folder) -> set:
    return {p.name for p in Path(folder).iterdir()}


def _table(path):
    """(comment lines, header, rows) of a CSV the CLI wrote."""
    lines = Path(path).read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    return comments, body[0].split(","), body[1:]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each command once: ``{name: (rc, stdout, stderr, out folder)}``."""
    tmp = tmp_path_factory.mktemp("inverse")
    out = {}

    def run(name, argv, folder=None):
        folder = tmp / (folder or name)
        out[name] = (*run_main([*argv, "--out", folder]), folder)

    run("synth_dilute", ["synth", "microgravity-cell-1d", *DILUTE, "--noise", "0.02",
                         "--seed", "3"])
    data = tmp / "synth_dilute" / "measured.csv"
    run("synth_dense", ["synth", "microgravity-cell-1d", *SET, "--noise", "0.02"])
    run("synth_dense_allowed", ["synth", "microgravity-cell-1d", *SET, "--noise", "0.02",
                                "--allow-packing"])
    # allowed first, then refused into the same folder: the folder must describe one run
    run("fit_dense_allowed", ["fit", "microgravity-cell-1d", data, *SET, "--param",
                              "rdiss_scale", "--allow-packing"], "fit_dense")
    out["fit_dense_allowed_files"] = _files(tmp / "fit_dense")
    out["fit_dense_allowed_json"] = json.loads((tmp / "fit_dense" / "fit.json").read_text())
    run("fit_dense", ["fit", "microgravity-cell-1d", data, *SET, "--param", "rdiss_scale"])
    run("sensitivity", ["sensitivity", "microgravity-cell-1d", *SET, "--param", "rdiss_scale",
                        "--sweep", "flow.nu_mean=0.2:0.4:3"])
    run("sensitivity_fail", ["sensitivity", "microgravity-cell-1d", *SET, "--param",
                             "rdiss_scale", "--sweep", "flow.nu_mean=0.3:0.55:2"])
    return out


def test_synth_out_is_a_folder_with_the_validity_block(runs):
    rc, stdout, err, out = runs["synth_dilute"]
    assert rc == 0, err
    assert _files(out) == {"measured.csv", "measured.json"}
    assert len(stdout.strip().splitlines()) == 1
    comments, header, rows = _table(out / "measured.csv")
    assert header == ["r_over_d", "sqrtT_over_dU", "sigma"] and len(rows) == 16
    assert "# units: r_over_d [d], sqrtT_over_dU [dU], sigma [dU]" in comments
    assert any("SIMULATED" in c for c in comments)
    meta = json.loads((out / "measured.json").read_text())
    assert all(k in meta for k in PROVENANCE)
    assert meta["validity"]["criteria"]["packing"]["violated"] is False
    assert meta["at_packing_limit"] is False
    # W / mean radius = 9 / 109.5 > 1/15: the annulus always carries the geometry note
    assert len(meta["geometry_notes"]) == 1
    assert err.count("gasgrain: note:") == 1


def test_synth_refuses_a_state_at_the_packing_limit(runs):
    rc, stdout, err, out = runs["synth_dense"]
    assert rc == 3 and stdout == ""
    assert _files(out) == {"failure.json"}
    last = err.strip().splitlines()[-1]
    assert "--allow-packing" in last and "Traceback" not in err
    failure = json.loads((out / "failure.json").read_text())
    e = failure["validity"]["criteria"]["packing"]
    assert e["violated"] is True and e["worst"] >= e["bound"] * (1 - 1e-2)
    assert failure["result"] == "packing_limit"


def test_synth_allow_packing_writes_the_violation(runs):
    rc, stdout, err, out = runs["synth_dense_allowed"]
    assert rc == 0, err
    assert _files(out) == {"measured.csv", "measured.json"}
    meta = json.loads((out / "measured.json").read_text())
    assert meta["at_packing_limit"] is True
    assert meta["validity"]["criteria"]["packing"]["violated"] is True
    warnings = [ln for ln in err.splitlines() if ln.startswith("gasgrain: warning:")]
    assert sum("packing" in ln.split(":", 3)[2] for ln in warnings) == 1
    assert len(warnings) == len(set(warnings))  # each distinct line once
    comments, _, _ = _table(out / "measured.csv")
    assert any("packing limit" in c for c in comments)


def test_fit_refuses_a_jammed_start_and_leaves_only_failure_json(runs):
    rc, stdout, err, out = runs["fit_dense"]
    assert rc == 3 and stdout == ""
    # the earlier --allow-packing run's fit.json, fit.csv, fit.png are gone
    assert runs["fit_dense_allowed_files"] == {"fit.json", "fit.csv", "fit.png"}
    assert _files(out) == {"failure.json"}
    last = err.strip().splitlines()[-1]
    assert "--allow-packing" in last and "initial state" in last
    failure = json.loads((out / "failure.json").read_text())
    assert failure["validity"]["criteria"]["packing"]["violated"] is True
    assert all(k in failure for k in PROVENANCE)
    assert "iterations" not in failure["summary"]  # refused before any fit step


def test_fit_allow_packing_records_validity(runs):
    rc, stdout, err, _ = runs["fit_dense_allowed"]
    assert rc == 0, err
    doc = runs["fit_dense_allowed_json"]
    assert doc["validity"]["criteria"]["packing"]["bound"] > 0
    assert doc["initial_state"]["at_packing_limit"] is True
    assert doc["at_packing_limit"] is True
    assert doc["geometry_notes"] and doc["cells"] == 16
    assert "initial state is at the packing limit" in err
    assert len(stdout.strip().splitlines()) == 1


def test_sensitivity_flags_each_sweep_point(runs):
    rc, stdout, err, out = runs["sensitivity"]
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert len(s["validity"]) == 3 and s["failed"] == []
    flags = [b["criteria"]["packing"]["violated"] for b in s["validity"]]
    assert flags == s["at_packing_limit"]
    # nu_mean = 0.40 is the scene that `gasgrain solve` refuses; 0.20 is far from packing
    assert flags[-1] is True and flags[0] is False
    assert s["violated"]["packing"] == [j for j, f in enumerate(flags) if f]
    packing_lines = [ln for ln in err.splitlines()
                     if ln.startswith("gasgrain: warning: packing")]
    assert len(packing_lines) == 1 and f"{sum(flags)} of 3 sweep points" in packing_lines[0]
    comments, header, rows = _table(out / "sensitivity.csv")
    assert header[:2] == ["nu_mean", "r_over_d"] and len(rows) == 48
    assert any(c.startswith("# units:") for c in comments)
    assert len(stdout.strip().splitlines()) == 1


def test_sensitivity_says_why_a_sweep_point_failed(runs):
    from gasgrain.solver import RESULTS

    rc, stdout, err, out = runs["sensitivity_fail"]
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] == [True, False] and s["validity"][1] is None
    (failed,) = s["failed"]
    assert failed["index"] == 1 and failed["value"] == 0.55
    # the reason is the solver's outcome code (gasgrain.solver.RESULTS), not a guess
    messages = [RESULTS[getattr(RESULTS, n)].rstrip(".") for n in
                ("max_steps_reached", "nonfinite", "line_search_failed")]
    assert any(failed["reason"].startswith(m) for m in messages), failed["reason"]
    _, header, rows = _table(out / "sensitivity.csv")
    bad = [r.split(",") for r in rows if r.startswith("0.55,")]
    assert len(bad) == 16 and all(c == "" for r in bad for c in r[2:])
    assert sum("did not converge" in ln for ln in err.splitlines()) == 1


# --------------------------------------------------------------------------- inputs
def _measured(tmp, name, text):
    p = Path(tmp) / name
    p.write_text(text)
    return p


GOOD = "r_over_d,sqrtT_over_dU,sigma\n106,0.2,0.01\n108,0.2,0.01\n110,0.2,0.01\n"


def _bad_cases(tmp):
    neg = _measured(tmp, "neg.csv", "r_over_d,sqrtT_over_dU,sigma\n106,0.2,0.01\n"
                                    "108,-0.2,0.01\n110,0.2,0.01\n")
    mm = _measured(tmp, "mm.csv", GOOD.replace("r_over_d", "r_over_d [mm]", 1))
    nu = _measured(tmp, "nu.csv", "r_over_d,sqrtT_over_dU,sigma,nu\n106,0.2,0.01,0.1\n"
                                  "108,0.2,0.01,-0.1\n110,0.2,0.01,0.1\n")
    good = _measured(tmp, "good.csv", GOOD)
    fit = ["fit", "microgravity-cell-1d"]
    return [
        ([*fit, good, "--param", "stokes", "--init", "stokes=inf"], ("--init", "finite")),
        ([*fit, good, "--param", "rdiss_scale", "--init", "rdiss_scale=1e400"], ("--init",)),
        ([*fit, good, "--param", "rdiss_scale", "--init", "rdiss_scale=nan"], ("--init",)),
        ([*fit, neg, "--param", "rdiss_scale"], ("neg.csv", "line 3", "sqrtT_over_dU")),
        ([*fit, mm, "--param", "rdiss_scale"], ("mm.csv", "r_over_d", "[mm]", "[d]")),
        ([*fit, nu, "--param", "rdiss_scale"], ("nu.csv", "line 3", "column nu")),
        ([*fit, good, "--param", "rdiss_scale", "--max-iter", "0"], ("--max-iter",)),
        (["sensitivity", "microgravity-cell-1d", "--param", "e", "--chunk", "0"],
         ("--chunk",)),
        (["sensitivity", "microgravity-cell-1d", "--param", "e", "--sweep",
          "flow.stokes=nan:2:3"], ("--sweep",)),
        (["synth", "microgravity-cell-1d", "--noise", "0.1", "--seed", "-1"], ("--seed",)),
    ]


def test_bad_inputs_are_rejected_before_the_model_is_built(tmp_path, monkeypatch):
    import gasgrain.cli.inference as cli

    def built(scene):
        raise AssertionError("the model was built before every input was checked")

    monkeypatch.setattr(cli, "cell_model", built)
    for argv, needles in _bad_cases(tmp_path):
        rc, stdout, err = run_main([*argv, "--out", tmp_path / "o"])
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1, (argv, err)
        assert lines[0].startswith("gasgrain: error:") and stdout == ""
        assert all(n in lines[0] for n in needles), (needles, lines[0])
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("case", [0, 4])
def test_bad_input_compiles_nothing_with_the_cache_off(case, tmp_path):
    argv, needles = _bad_cases(tmp_path)[case]
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", GASGRAIN_NO_CACHE="1")
    p = subprocess.run([sys.executable, "-m", "gasgrain", *map(str, argv), "--out",
                        str(tmp_path / "o")], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=300)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert "compiling" not in p.stderr and all(n in lines[0] for n in needles)
    assert not (tmp_path / "o").exists()


def test_measured_units_understood_or_rejected(tmp_path):
    from inference.measured import read_profile_csv

    own = GOOD.replace("r_over_d,sqrtT_over_dU,sigma",
                       "r_over_d [d],sqrtT_over_dU [dU],sigma [1]")
    d = read_profile_csv(_measured(tmp_path, "own.csv", own))
    np.testing.assert_array_equal(d.r_over_d, [106, 108, 110])
    for head, col in (("r_over_d [mm],sqrtT_over_dU,sigma", "r_over_d"),
                      ("r_over_d,sqrtT_over_dU [m/s],sigma", "sqrtT_over_dU"),
                      ("r_over_d,sqrtT_over_dU,sigma [K]", "sigma")):
        f = _measured(tmp_path, "u.csv", GOOD.replace("r_over_d,sqrtT_over_dU,sigma", head))
        with pytest.raises(ValueError, match=f"column {col} has the unit"):
            read_profile_csv(f)
    # a unit on a column the reader ignores does not matter
    extra = GOOD.replace("sigma\n", "sigma,T [K]\n").replace("0.01\n", "0.01,300\n")
    assert len(read_profile_csv(_measured(tmp_path, "x.csv", extra))) == 3
    # zero is a temperature; a negative sqrt(T) is not
    zero = GOOD.replace("108,0.2", "108,0")
    assert read_profile_csv(_measured(tmp_path, "z.csv", zero)).sqrtT_over_dU[1] == 0


def test_written_profile_reads_back_through_its_own_units(tmp_path):
    from inference.measured import MeasuredProfile, read_profile_csv, write_profile_csv

    data = MeasuredProfile(np.array([1.0, 2.0]), np.array([0.2, 0.3]), np.array([0.01, 0.02]),
                           ["SIMULATED DATA - test"])
    f = tmp_path / "w.csv"
    write_profile_csv(f, data)
    assert any(ln.startswith("# units:") for ln in f.read_text().splitlines())
    back = read_profile_csv(f)
    np.testing.assert_array_equal(back.sigma, data.sigma)


# --------------------------------------------------------------------------- plots
def test_sensitivity_figure_marks_failed_and_packed_rows():
    import matplotlib.colors as mcolors

    from gasgrain.cli.inference import sensitivity_figure
    from inference.sensitivity import SensitivityMap

    r = np.linspace(105.5, 113.5, 8)
    values = np.array([0.1, 0.2, 0.3, 0.4])
    S = np.tile(np.linspace(-1, 1, 8), (4, 1))[:, :, None]
    ok = np.array([True, True, False, True])
    S[~ok] = np.nan
    sm = SensitivityMap(("rdiss_scale",), "nu_mean", values, r, np.ones((4, 8)), S, ok)
    packed = np.array([False, False, False, True])
    fig = sensitivity_figure(sm, False, "test", packed)
    ax, cax = fig.axes[0], fig.axes[1]
    assert "nu_mean" in ax.get_ylabel() and "[1]" in ax.get_ylabel()
    assert "r/d" in ax.get_xlabel()
    assert cax.get_ylabel().strip() != ""
    mesh = ax.collections[0]
    assert mcolors.to_rgba(mesh.get_cmap().get_bad())[:3] != (1.0, 1.0, 1.0)
    grey = [p for p in ax.patches if p.get_hatch() and p.get_facecolor()[3] > 0]
    assert len(grey) == 1 and grey[0].get_facecolor()[:3] != (1.0, 1.0, 1.0)
    red = [p for p in ax.patches if p.get_hatch() and p.get_facecolor()[3] == 0]
    assert len(red) == 1
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("did not converge" in t for t in legend) and any("packing" in t for t in legend)


def test_fit_figure_labels_depth_average_and_packing():
    from gasgrain.cli.inference import fit_figure
    from inference.fit import FitResult
    from inference.measured import MeasuredProfile

    r = np.array([106.0, 108.0, 110.0])
    data = MeasuredProfile(r, np.array([0.2, 0.21, 0.22]), np.full(3, 0.01), [])
    res = FitResult(("rdiss_scale",), np.array([1.0]), np.array([0.1]), np.eye(1),
                    np.eye(1), 1.0, 2, 3, True, 4, "lm", r, np.array([0.2, 0.2, 0.2]),
                    np.zeros(3))
    fig = fit_figure(data, res, "t", depth_averaged=True, packed=True)
    top, bottom = fig.axes
    assert "depth-averaged" in top.get_ylabel()
    assert bottom.get_xlabel().startswith("r/d") and bottom.get_ylabel().strip()
    fitted = [ln for ln in top.get_lines() if "fit" in ln.get_label()]
    assert fitted and fitted[0].get_linestyle() == "--"
    assert "depth-averaged" not in fit_figure(data, res, "t").axes[0].get_ylabel()
