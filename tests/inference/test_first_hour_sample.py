"""``gasgrain sample`` as a new user meets it: progress, diagnostics, trace plot, ArviZ file,
validity of the sampled states, and inputs checked before any work.

One small run per module on the 1D dilute cell (16 cells, frictionless bumps, nu_mean = 0.05:
the cell of tests/inference/test_posterior.py, so the compiled programs are shared), 2 chains
of 30 draws after 20 warm-up steps: deliberately too few draws, so the ESS check must fail.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from gasgrain.cli.main import main
from gasgrain.scenes.couette import model_from_scene, params_from_scene
from gasgrain.scenes.spec import load_scene
from gasgrain.scenes.validity import CRITERIA
from inference import measured


SCENE = "microgravity-cell-1d"
BASE = ["geometry.cells=16", "effects.bump_friction=false", "flow.nu_mean=0.05"]
CHAINS, DRAWS, WARMUP, PRED = 2, 30, 20, 8


def _sets(sets):
    return sum((["--set", s] for s in sets), [])


def _table(path):
    """Header and rows of a CSV written with ``# `` comment lines."""
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    return lines[0].split(","), np.loadtxt(lines[1:], delimiter=",", ndmin=2)


@pytest.fixture(scope="module")
def csv(tmp_path_factory):
    sc = load_scene(SCENE, BASE)
    model, params = model_from_scene(sc), params_from_scene(sc)
    data = measured.synthesize(model, params, 0.02, 11)
    path = tmp_path_factory.mktemp("first_hour") / "m.csv"
    measured.write_profile_csv(path, data)
    return path


@pytest.fixture(scope="module")
def run(csv, tmp_path_factory):
    out = tmp_path_factory.mktemp("first_hour_run") / "out"
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        rc = main(["sample", SCENE, str(csv), *_sets(BASE), "--param", "rdiss_scale",
                   "--chains", str(CHAINS), "--draws", str(DRAWS), "--warmup", str(WARMUP),
                   "--seed", "2", "--predictive-draws", str(PRED), "--out", str(out)])
    doc = json.loads((out / "posterior.json").read_text()) if rc == 0 else None
    return rc, out, doc, err.getvalue().splitlines(), std.getvalue().splitlines()


def test_sample_writes_trace_plot_beside_corner_plot(run):
    rc, out, doc, err, std = run
    assert rc == 0, err
    import matplotlib.image as mpimg

    for name in ("corner.png", "trace.png"):
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
        assert img[..., :3].std() > 0.01  # not a blank canvas
    # one summary line on stdout naming every file it wrote
    assert len(std) == 1 and "trace.png" in std[0] and "corner.png" in std[0]


def test_progress_bar_covers_warmup_and_sampling_on_stderr(run):
    rc, out, doc, err, std = run
    assert rc == 0
    bar = [ln for ln in err if ln.startswith(("warm-up:", "sampling:"))]
    # stderr is not a terminal here: a line at the start and one at the end, not one per step
    assert 2 <= len(bar) <= 6, bar
    total = WARMUP + DRAWS  # one bar over both phases, one step per transition of all chains
    assert bar[-1].startswith("sampling: 100%") and f"{total}/{total}" in bar[-1]
    assert f"{CHAINS} chains" in bar[-1] and "divergent" in bar[-1]
    assert not any("\r" in ln for ln in err)


def test_posterior_json_records_thresholds_flags_and_warns_on_low_ess(run):
    rc, out, doc, err, std = run
    assert rc == 0
    d = doc["diagnostics"]
    assert d["thresholds"]["rhat_max"] == 1.01
    assert d["thresholds"]["ess_min_per_chain"] == 100
    assert d["thresholds"]["ess_bulk_min"] == d["thresholds"]["ess_tail_min"] == 100 * CHAINS
    f = d["flags"]["rdiss_scale"]
    assert set(f) == {"rhat", "ess_bulk", "ess_tail"}
    # 60 draws in all cannot reach a bulk ESS of 200 (3.3 times the number of draws)
    assert f["ess_bulk"] is True and d["ok"] is False
    p = doc["params"]["rdiss_scale"]
    assert f["rhat"] == (p["rhat"] > 1.01)
    assert f["ess_tail"] == (p["ess_tail"] < 200)
    warns = [ln for ln in err if ln.startswith("gasgrain: warning:")]
    ess = [ln for ln in warns if "bulk ESS below 100 per chain" in ln]
    assert len(ess) == 1 and "--draws" in ess[0]
    assert len(d["warnings"]) == len(set(d["warnings"]))
    for line in d["warnings"]:  # each recorded warning printed once
        assert sum(ln == f"gasgrain: warning: {line}" for ln in warns) == 1


def test_posterior_json_records_validity_shares_of_the_draws(run):
    rc, out, doc, err, std = run
    assert rc == 0
    v = doc["validity"]
    assert v["at_packing_limit"] is False and v["start"]["criteria"]["packing"]["violated"] is False
    dv = v["draws"]
    n = dv["draws_evaluated"]
    assert n == doc["predictive"]["draws_solved"] and 1 <= n <= PRED
    assert dv["draws_total"] == CHAINS * DRAWS
    # every solution criterion has a share; the geometry's gap/radius is a note, not a share
    assert set(dv["share_violated"]) == set(CRITERIA) - {"gap_over_radius"}
    for share in dv["share_violated"].values():
        assert 0.0 <= share <= 1.0 and abs(share * n - round(share * n)) < 1e-9
    assert dv["any_violated"] >= max(dv["share_violated"].values())
    # a dilute cell (nu_mean = 0.05) is nowhere near the packing limit
    assert dv["share_violated"]["packing"] == 0.0
    # P1's annulus: gap / mean radius = 9 / 109.5 > 1/15, printed once as a note
    assert len(doc["geometry_notes"]) == 1 and "1/15" in doc["geometry_notes"][0]
    assert sum(ln.startswith("gasgrain: note: gap/mean radius") for ln in err) == 1
    for key in ("gasgrain_version", "jax_version", "command_line", "date", "resolved_scene"):
        assert key in doc


def test_arviz_round_trip_summary_equals_the_draws(run, csv):
    rc, out, doc, err, std = run
    assert rc == 0
    az = pytest.importorskip("arviz", reason="the arviz extra is not installed")
    assert doc["arviz"]["written"] is True and (out / "posterior.nc").is_file()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata = az.from_netcdf(str(out / "posterior.nc"))
        summary = az.summary(idata, round_to="none")
        import matplotlib

        matplotlib.use("Agg")
        axes = az.plot_trace(idata)
    cols, rows = _table(out / "draws.csv")
    x = rows[:, cols.index("rdiss_scale")]
    assert idata.posterior["rdiss_scale"].shape == (CHAINS, DRAWS)
    # draws.csv holds 10 significant digits
    np.testing.assert_allclose(summary.loc["rdiss_scale", "mean"], x.mean(), rtol=1e-9)
    np.testing.assert_allclose(summary.loc["rdiss_scale", "sd"], x.std(ddof=1), rtol=1e-8)
    # the draws of chain 1 in order
    np.testing.assert_allclose(idata.posterior["rdiss_scale"].values[1],
                               x[rows[:, cols.index("chain")] == 1], rtol=1e-9)
    assert int(idata.sample_stats["diverging"].sum()) == int(rows[:, cols.index("divergent")].sum())
    np.testing.assert_array_equal(idata.observed_data["sqrtT_over_dU"].values,
                                  measured.read_profile_csv(csv).sqrtT_over_dU)
    assert np.shape(axes) == (1, 2)  # one parameter: its density and its trace


def test_sample_refuses_a_start_at_the_packing_limit(tmp_path, capsys):
    """The dense cell (nu_mean = 0.40) jams at the outer wall: the least-squares state that
    would start the chains is refused like `gasgrain solve` refuses it (exit 3, failure.json
    only, the message mentions --allow-packing)."""
    sets = BASE[:2]
    sc = load_scene(SCENE, sets)
    model, params = model_from_scene(sc), params_from_scene(sc)
    data = measured.synthesize(model, params, 0.02, 5)
    csv = tmp_path / "dense.csv"
    measured.write_profile_csv(csv, data)
    out = tmp_path / "out"
    rc = main(["sample", SCENE, str(csv), *_sets(sets), "--param", "rdiss_scale", "--chains",
               "2", "--draws", "10", "--warmup", "0", "--out", str(out)])
    err = capsys.readouterr().err.splitlines()
    assert rc == 3
    assert sorted(p.name for p in out.iterdir()) == ["failure.json"]
    fail = json.loads((out / "failure.json").read_text())
    assert fail["validity"]["criteria"]["packing"]["violated"] is True
    assert "--allow-packing" in err[-1] and err[-1].startswith("gasgrain: outside the theory:")
    # --allow-packing samples anyway, the violation recorded and printed; the folder then
    # describes this run (the earlier failure.json removed)
    rc = main(["sample", SCENE, str(csv), *_sets(sets), "--param", "rdiss_scale", "--chains",
               "2", "--draws", "10", "--warmup", "0", "--predictive-draws", "2",
               "--allow-packing", "--out", str(out)])
    err = capsys.readouterr().err.splitlines()
    assert rc == 0
    names = {p.name for p in out.iterdir()}
    assert "failure.json" not in names and {"posterior.json", "trace.png"} <= names
    doc = json.loads((out / "posterior.json").read_text())
    assert doc["validity"]["at_packing_limit"] is True and doc["validity"]["allow_packing"]
    packing = [ln for ln in err if ln.startswith("gasgrain: warning: packing:")]
    assert len(packing) == 1 and "--allow-packing" in packing[0]


BAD_INPUTS = {
    "unknown prior": ["--prior", "rdiss_scale=foo(1,2)"],
    "prior of a parameter not sampled": ["--prior", "e=normal(0.9,0.1)"],
    "overflowing prior argument": ["--prior", "rdiss_scale=lognormal(0,1e400)"],
    "no chains": ["--chains", "0"],
    "too few draws": ["--draws", "3"],
    "negative seed": ["--seed", "-1"],
    "target accept nan": ["--target-accept", "nan"],
    "unknown parameter": ["--param", "bogus"],
    "reparam without e": ["--reparam", "dissipation"],
    "unknown scene key": ["--set", "flow.stoke=3"],
}

_CHECK = r"""
import contextlib, io, json, sys
import jax
from gasgrain import compilation
compilation.use_fast_xla_flags()
compiled = []
jax.monitoring.register_event_duration_secs_listener(
    lambda name, *a, **k: compiled.append(name) if "compile" in name else None)
from gasgrain.cli.main import main
cases = json.loads(sys.argv[1])
result = {}
for name, argv in cases.items():
    err = io.StringIO()
    n0 = len(compiled)
    with contextlib.redirect_stderr(err):
        rc = main(argv)
    result[name] = dict(rc=rc, stderr=err.getvalue(), compiled=len(compiled) - n0)
print(json.dumps(result))
"""


def test_bad_inputs_exit_2_with_one_line_and_compile_nothing(csv, tmp_path):
    """With the compilation cache off, each bad input exits 2 with exactly one stderr line,
    no compile note, and no compilation (JAX's compile events counted), before the model is
    built. The CSV itself is a valid one, so only the option is at fault; a bad CSV too."""
    good = [SCENE, str(csv), *_sets(BASE), "--param", "rdiss_scale", "--out",
            str(tmp_path / "never")]
    cases = {k: ["sample", *good, *extra] for k, extra in BAD_INPUTS.items()}
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("r_over_d,sqrtT_over_dU,sigma\n110,-0.1,0.01\n111,0.1,0.01\n")
    cases["negative sqrtT in the CSV"] = ["sample", SCENE, str(bad_csv), *_sets(BASE),
                                          "--param", "rdiss_scale", "--out",
                                          str(tmp_path / "never")]
    env = dict(os.environ, GASGRAIN_NO_CACHE="1", JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", _CHECK, json.dumps(cases)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.splitlines()[-1])
    for name, r in result.items():
        lines = r["stderr"].splitlines()
        assert r["rc"] == 2, (name, r)
        assert len(lines) == 1 and lines[0].startswith("gasgrain: error: "), (name, lines)
        assert "compiling" not in r["stderr"], name
        assert r["compiled"] == 0, (name, r)
    assert not (tmp_path / "never").exists()


def test_without_a_netcdf_backend_nothing_is_written_and_the_note_says_why(tmp_path,
                                                                        monkeypatch):
    from inference import posterior

    monkeypatch.setattr(posterior, "_netcdf_engine", lambda: None)
    assert posterior.arviz_available() is False
    out = posterior.write_netcdf(None, tmp_path / "posterior.nc")
    assert out["written"] is False and "gasgrain[arviz]" in out["note"]
    assert not (tmp_path / "posterior.nc").exists()
