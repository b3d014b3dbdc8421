"""Failure reports of the Couette driver tell the truth (issue 13, class 5).

The dilute cell (nu_mean = 0.05) at St = 1 and 10 on a small grid (32 cells): Stokes
continuation reaches a tame state near St = 11 and fails below; the report must not read a
jam (``nu -> 1.000``) off an iterate whose residual blew up, must name the mode and hold the
last iterate's and the last converged state's extremes, finite. A line-search failure early in
the budget must not ask for more steps. The CLI's one line is the diagnosis + first suggestion.
One 1D model is compiled for the whole module (~15 s on a loaded 2-core machine); the
very dilute cell (nu_mean = 0.02) must converge with half its Newton budget to spare.
"""

import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import gasgrain
import gasgrain.cli.solve as solve_cli
from gasgrain.cli.main import main
from gasgrain.scenes import load_scene
from gasgrain.scenes.couette import make_residual, residual_parts, solve_couette, solve_scene
from gasgrain.scenes.couette.diagnostics import failure_report
from gasgrain.scenes.couette.parameters import model_from_scene, params_from_scene
from gasgrain.solver import RESULTS

gasgrain.enable_float64()

SMALL = ["geometry.cells=32"]


def _text(rep):
    return " ".join([rep["message"], *rep["suggestions"], *rep["notes"]])


@pytest.fixture(scope="module")
def dilute():
    out = {}
    for st in (1.0, 10.0):
        scene = load_scene("microgravity-cell-dilute", SMALL + [f"flow.stokes={st}"])
        out[st] = (scene, solve_scene(scene))
    return out


@pytest.mark.parametrize("st", [1.0, 10.0])
def test_dilute_low_stokes_report_is_truthful(dilute, st):
    _, res = dilute[st]
    if res.converged:  # a solver that reaches the steady state is fine too
        assert np.all(np.isfinite(res.profile["T_over_dU2"]))
        return
    rep = res.failure
    json.dumps(rep, allow_nan=False)  # finite numbers only
    assert rep["mode"] in ("nonfinite", "line_search", "step_budget", "bounds")
    assert rep["diagnosis"]["mode"] == rep["mode"]
    last = rep["last_iterate"]
    assert set(last) >= {"judged", "nu", "T_over_dU2"}
    if not last["judged"]:
        # no physical reading from an iterate that is not a state of the flow
        assert "jams" not in _text(rep) and "nu -> 1.000" not in _text(rep)
    if rep["mode"] != "step_budget":
        assert not any("max_steps" in s for s in rep["suggestions"])
    # the Stokes continuation says how far it got, and the state it reached is physical
    cont = rep["stokes_continuation"]
    assert cont["converged"] and cont["converged"][-1] > st
    reached = rep["last_converged"]
    assert 0 < reached["nu"]["max"] < 0.64 and reached["T_over_dU2"]["min"] > 0
    assert f"St = {cont['converged'][-1]:g}" in rep["notes"][0]


def test_line_search_failure_does_not_ask_for_more_steps(dilute):
    scene, _ = dilute[10.0]
    sc = load_scene("microgravity-cell-dilute", SMALL + ["flow.stokes=50"])
    model, params = model_from_scene(sc), params_from_scene(sc)
    sol = solve_couette(model, params)
    assert sol.result == RESULTS.successful
    # the record of a solve that stopped in the line search at step 3 of 60, from a physical
    # iterate with a residual that had stalled
    hist = jnp.full_like(sol.residual_history, jnp.nan).at[:4].set(jnp.array([2.0, 1.5, 1.4,
                                                                               1.39]))
    bad = eqx.tree_at(lambda s: (s.result, s.steps, s.residual_history), sol,
                      (RESULTS.line_search_failed, jnp.asarray(3), hist))
    state = residual_parts(sol.Y, sol.z[0], params, model)["state"]
    rep = failure_report(model, params, bad, make_residual(model), state)
    assert rep["mode"] == "line_search" and "after 3 of 60" in rep["message"]
    assert not any("max_steps" in s for s in rep["suggestions"])
    assert rep["last_iterate"]["judged"] and "jams" not in _text(rep)
    json.dumps(rep, allow_nan=False)


def test_cli_line_is_diagnosis_and_first_suggestion(dilute, monkeypatch, capsys, tmp_path):
    scene, res = dilute[1.0]
    if res.converged:
        pytest.skip("the dilute cell converged at St = 1")
    monkeypatch.setattr(solve_cli, "_load_solver", lambda: (lambda sc, progress=False: res))
    out = tmp_path / "o"
    rc = main(["solve", "microgravity-cell-dilute", *sum((["--set", s] for s in
                                                          SMALL + ["flow.stokes=1"]), []),
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 3 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    saved = json.loads((out / "failure.json").read_text())
    assert saved["mode"] == res.failure["mode"] and "last_iterate" in saved
    # the CLI's suggestions are the tried advice (tests/scenes/test_advice.py)
    assert saved["suggestions"] == [a["text"] for a in saved["advice"]]
    assert res.failure["message"] in err and f"try: {saved['suggestions'][0]}" in err


def test_very_dilute_cell_converges_with_margin(dilute):
    """nu_mean = 0.02 crawled through 54 of its 60 Newton steps from the cautious pseudo-time
    start; the 1D cold start now tries a bolder one first. Same model as the fixture."""
    res = solve_scene(load_scene("microgravity-cell-dilute", SMALL + ["flow.nu_mean=0.02"]))
    assert res.converged and res.summary["stokes_continuation"] == []
    assert res.summary["newton_iterations"] <= 30  # at most half of numerics.max_steps = 60
    # the solid mass is the scene's (a converged, not merely stopped, solve)
    assert abs(float(np.mean(res.profile["nu"])) - 0.02) < 2e-3


@pytest.mark.parametrize("nu_mean", [0.005, 0.01])
def test_the_bold_start_keeps_the_dilutest_cells(dilute, nu_mean):
    """At nu_mean = 0.005 and 0.01 the cautious pseudo-time start fails within its 60 steps
    and the bold one converges in 22-28: its step limit (``FAST_STEP_LIMIT``) must leave
    them that many. Same model as the fixture."""
    from gasgrain.scenes.couette import solve as drv

    assert drv.FAST_STEP_LIMIT >= 32
    res = solve_scene(load_scene("microgravity-cell-dilute", SMALL + [f"flow.nu_mean={nu_mean}"]))
    assert res.converged and res.summary["stokes_continuation"] == []
    assert abs(float(np.mean(res.profile["nu"])) - nu_mean) < 0.1 * nu_mean


def test_near_equal_wall_speeds_are_not_called_a_jam(dilute):
    """Walls at 1.0 and 0.999: a rigid rotation of 999 dU; the report names the mean speed
    and draws no jam from the iterate (issue 13)."""
    res = solve_scene(load_scene("microgravity-cell-dilute", SMALL + [
        "flow.inner_speed=1.0", "flow.outer_speed=0.999"]))
    if res.converged:
        return
    rep = res.failure
    assert "jams" not in _text(rep)
    assert any(n.startswith("the walls' mean speed is 999 dU") for n in rep["notes"])
    json.dumps(rep, allow_nan=False)
