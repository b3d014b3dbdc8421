"""Posterior sampling on the 2D (r, z) cell: ``gasgrain sample`` on a depth-averaged profile.

One tiny 2D cell (8 x 4, frictionless bumps, dilute) per module; the synthetic profile, the
fit that starts the chains, the sampler (one warm-started 2D Newton-Krylov solve and the
implicit gradient at the 2D root per log-density evaluation) and the predictive band (the
fit's compiled solver) each compile once. Few draws: this checks that the 2D path runs,
writes its outputs and rejects a failed solve, not the posterior's accuracy (the 1D tests
and the linear-Gaussian model do that through the same code).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gasgrain.cli.main import main
from gasgrain.scenes.couette import model_from_scene, params_from_scene
from gasgrain.scenes.spec import load_scene
from inference import measured, posterior


SETS = ["geometry.cells=8", "geometry.cells_z=4", "effects.bump_friction=false",
        "flow.nu_mean=0.05"]


@pytest.fixture(scope="module")
def cell2d(tmp_path_factory):
    sc = load_scene("microgravity-cell", SETS)
    model, params = model_from_scene(sc), params_from_scene(sc)
    assert model.dimensions == 2 and model.nz == 4
    data = measured.synthesize(model, params, 0.02, seed=3)
    csv = tmp_path_factory.mktemp("post2d") / "m.csv"
    measured.write_profile_csv(csv, data)
    return model, params, data, csv


@pytest.mark.slow
def test_cli_sample_runs_on_the_2d_cell_and_rejects_failed_solves(cell2d, tmp_path):
    model, params, data, csv = cell2d
    sets = sum((["--set", s] for s in SETS), [])
    out = tmp_path / "out"
    rc = main(["sample", "microgravity-cell", str(csv), *sets, "--param", "rdiss_scale",
               "--chains", "2", "--draws", "12", "--warmup", "10", "--seed", "1",
               "--predictive-draws", "4", "--out", str(out)])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir() if p.name != "posterior.nc") == [
        "corner.png", "draws.csv", "posterior.json", "predictive.csv", "predictive.png",
        "trace.png"]
    doc = json.loads((out / "posterior.json").read_text())
    assert doc["dimensions"] == 2 and doc["cells_z"] == 4 and doc["cells"] == 8
    p = doc["params"]["rdiss_scale"]
    assert np.isfinite(p["mean"]) and p["sd"] > 0 and "rhat" in p
    assert doc["predictive"]["failed_solves"] == 0 and doc["predictive"]["draws_solved"] == 4
    assert isinstance(doc["failed_solves"], int) and doc["forward_solves"] > 0
    lines = [ln for ln in (out / "draws.csv").read_text().splitlines()
             if not ln.startswith("#")]  # comment and units lines, then the header
    rows = np.loadtxt(lines[1:], delimiter=",")
    assert rows.shape[0] == 24 and np.all(np.isfinite(rows))
    # the sampled positions are solvable; the posterior sits near the least-squares value
    assert abs(p["mean"] - p["fit_value"]) < 5 * p["fit_stderr"]
    # a solve that cannot converge (NaN warm start) is -inf with a zero gradient, not NaN:
    # the sampler's own compiled 2D program, so nothing compiles again
    Y, z = model_state(model, params)
    lp, grad, ok = posterior.log_density_at(model, params, data, ["rdiss_scale"],
                                            np.array([[0.0], [0.1]]),
                                            (np.full_like(Y, np.nan), z), chains=2)
    assert not ok.any() and np.all(np.isneginf(lp)) and np.all(grad == 0.0)
    # point values in depth are refused before any solve (exit 2, nothing written)
    pts = measured.MeasuredProfile(data.r_over_d, data.sqrtT_over_dU, data.sigma,
                                   z_over_d=np.full(len(data), 0.5))
    csv_pts = tmp_path / "pts.csv"
    measured.write_profile_csv(csv_pts, pts)
    bad = tmp_path / "bad"
    assert main(["sample", "microgravity-cell", str(csv_pts), *sets, "--param", "rdiss_scale",
                 "--out", str(bad)]) == 2
    assert not bad.exists()


def model_state(model, params):
    """A converged 2D state (the fit's starting solve, compiled already)."""
    from inference import forward

    ev = forward.evaluate(model, params)
    assert bool(ev.ok)
    return ev.Y, ev.z
