"""Advice that works (issue 27, item 7): each kind of suggestion ``failure.json`` makes is
applied, as the arguments it names, to the case that produced it, and must help: the new run
converges below the packing limit (or, for ``--allow-packing``, writes the solution). And
``gasgrain solve --start-from DIR``: a converged neighbour's state starts a solve that fails
cold, takes fewer Newton steps than a cold start, and a state of another grid or other
unknowns exits 2 before any solver is loaded.

Every run goes through the command line in this process (``gasgrain.cli.main.main``), on 1D
cells of 32 cells, so the compiled programs are shared by the whole module.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import gasgrain.cli.solve as solve_cli
from gasgrain.cli.main import main
from gasgrain.scenes.diagnosis import ADVICE_KINDS, AdviceCase, Trial, search_advice

SMALL = ("geometry.cells=32",)
#: Suggestions of the issue's hard cases that did not help when applied as written.
DROPPED = ("less dissipative", "refine", "converged neighbour")


def _sets(items):
    return [a for item in items for a in ("--set", item)]


def _solve(capsys, scene, items, out, *extra):
    rc = main(["solve", scene, *_sets(SMALL + tuple(items)), "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


def _failure(capsys, tmp_path_factory, scene, items):
    out = tmp_path_factory.mktemp("fail") / "out"
    rc, err = _solve(capsys, scene, items, out)
    assert rc == 3, err
    assert sorted(p.name for p in out.iterdir()) == ["failure.json"]
    return out, _json(out / "failure.json"), err


def _check_advice_shape(fail):
    advice = fail["advice"]
    assert advice and fail["suggestions"] == [a["text"] for a in advice]
    for a in advice:
        assert a["kind"] in ADVICE_KINDS and a["checked"]
        # a suggestion is arguments of the command, first in its text
        head = (" ".join(a["args"]) if a["first_args"] is None
                else "solve with " + " ".join(a["first_args"]))
        assert a["text"].startswith(head)
        assert not any(word in a["text"] for word in DROPPED)


def _apply(capsys, tmp_path, scene, items, advice, name):
    out = tmp_path / name
    rc, err = _solve(capsys, scene, items, out, *advice["args"])
    return rc, err, out


@pytest.fixture(scope="module")
def jammed(tmp_path_factory):
    """The dense 1D cell at its defaults (St 50): converged at the packing limit."""
    out = tmp_path_factory.mktemp("jammed") / "out"
    assert main(["solve", "microgravity-cell-1d", *_sets(SMALL), "--out", str(out)]) == 3
    return _json(out / "failure.json")


@pytest.fixture(scope="module")
def dilute_state(tmp_path_factory):
    """The folder of a converged dilute cell (St 50), with its state.npz."""
    out = tmp_path_factory.mktemp("state") / "dilute"
    assert main(["solve", "microgravity-cell-dilute", *_sets(SMALL), "--out", str(out)]) == 0
    assert (out / "state.npz").is_file()
    return out


def test_jammed_dense_cell_advice_helps(jammed, capsys, tmp_path):
    """The dense 1D cell packs at St 50 (nu 0.638): raise St, lower nu_mean or write it."""
    fail = jammed
    assert fail["result"] == "packing_limit"
    _check_advice_shape(fail)
    kinds = [a["kind"] for a in fail["advice"]]
    assert kinds == ["raise_stokes", "lower_nu_mean", "allow_packing"]
    for a in fail["advice"]:
        rc, err, out = _apply(capsys, tmp_path, "microgravity-cell-1d", (), a, a["kind"])
        assert rc == 0, (a["text"], err)
        summary = _json(out / "summary.json")
        packed = summary["validity"]["criteria"]["packing"]["violated"]
        if a["kind"] == "allow_packing":
            assert packed and "gasgrain: warning: packing" in err
        else:
            assert not packed
            key, value = a["args"][1].split("=")
            new = float(value)
            # in the direction that un-jams: more gas-free (larger St) or fewer grains
            assert new > 50.0 if key == "flow.stokes" else new < 0.40
            assert summary["scene"]["flow"][key.split(".")[1]] == new


def test_turning_point_of_the_dilute_cell_advice_helps(capsys, tmp_path, tmp_path_factory):
    """The dilute cell at St 10: the Stokes continuation turns back near St 11.5; the advice
    is an St above the last one it reached, or the gas momentum equation (which the issue
    found to diverge where it was given without a trial)."""
    _, fail, _ = _failure(capsys, tmp_path_factory, "microgravity-cell-dilute",
                          ("flow.stokes=10",))
    _check_advice_shape(fail)
    kinds = [a["kind"] for a in fail["advice"]]
    assert kinds[0] == "raise_stokes" and set(kinds) <= {"raise_stokes", "gas_momentum"}
    reached = fail["stokes_continuation"]["converged"][-1]
    for a in fail["advice"]:
        rc, err, out = _apply(capsys, tmp_path, "microgravity-cell-dilute",
                              ("flow.stokes=10",), a, a["kind"])
        assert rc == 0, (a["text"], err)
        summary = _json(out / "summary.json")
        assert not summary["validity"]["criteria"]["packing"]["violated"]
        if a["kind"] == "raise_stokes":
            assert float(a["args"][1].split("=")[1]) >= reached > 10.0


def test_start_from_a_neighbour_where_the_cold_start_fails(capsys, tmp_path, tmp_path_factory):
    """The dry cell at e = 0.6 fails cold (the residual blows up); the advice is to solve the
    built-in e = 0.95 first and start from it, which converges."""
    items = ("material.e=0.6",)
    fail_out, fail, _ = _failure(capsys, tmp_path_factory, "microgravity-cell-dry", items)
    assert fail["mode"] in ("nonfinite", "line_search", "bounds", "step_budget")
    _check_advice_shape(fail)
    (a,) = fail["advice"]
    assert a["kind"] == "start_from" and "--start-from" in a["args"]
    first = a["first_args"]
    assert first[first.index("--out") + 1] == f"{fail_out}-start"
    rc, err = _solve(capsys, "microgravity-cell-dry", items, first[-1], *first[:-2])
    assert rc == 0, err
    assert (Path(first[-1]) / "state.npz").is_file()
    rc, err, out = _apply(capsys, tmp_path, "microgravity-cell-dry", items, a, "warm")
    assert rc == 0, (a["text"], err)
    summary = _json(out / "summary.json")
    assert summary["scene"]["material"]["e"] == 0.6
    assert summary["initial_guess"]["guess"] == "given"
    assert "start_failed" not in summary["initial_guess"]
    assert summary["start_from"] == first[-1]


def test_start_from_takes_fewer_newton_steps(capsys, tmp_path):
    """A warm start from the converged St = 20 dilute cell solves St = 25 in fewer Newton
    steps than the cold start (both from summary.json)."""
    assert _solve(capsys, "microgravity-cell-dilute", ("flow.stokes=20",), tmp_path / "a")[0] == 0
    rc, _ = _solve(capsys, "microgravity-cell-dilute", ("flow.stokes=25",), tmp_path / "cold")
    assert rc == 0
    rc, _ = _solve(capsys, "microgravity-cell-dilute", ("flow.stokes=25",), tmp_path / "warm",
                   "--start-from", str(tmp_path / "a"))
    assert rc == 0
    cold = _json(tmp_path / "cold" / "summary.json")
    warm = _json(tmp_path / "warm" / "summary.json")
    assert warm["initial_guess"]["guess"] == "given"
    assert 0 < warm["newton_iterations"] < cold["newton_iterations"]
    # the same root: the profiles agree to the solver's tolerance
    cols = [ln for ln in (tmp_path / "cold" / "profile.csv").read_text().splitlines()
            if not ln.startswith("#")]
    wols = [ln for ln in (tmp_path / "warm" / "profile.csv").read_text().splitlines()
            if not ln.startswith("#")]
    assert cols[0] == wols[0] and len(cols) == len(wols) == 33
    for c, w in zip(cols[1:], wols[1:]):
        assert [float(x) for x in c.split(",")] == pytest.approx(
            [float(x) for x in w.split(",")], rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("items, key", [
    (("geometry.cells=16",), "geometry.cells"),
    (("effects.gas_momentum=true",), "effects.gas_momentum"),
    (("geometry.dimensions=2", "geometry.cells_z=6"), "geometry.dimensions"),
    (("geometry.stretch=0.5",), "geometry.stretch"),
])
def test_start_from_another_grid_exits_2_before_any_solve(capsys, tmp_path, monkeypatch,
                                                          dilute_state, items, key):
    """A state of another grid or other unknowns exits 2 with one line naming the key, and
    the solver is never loaded (so nothing is compiled)."""
    state_dir = dilute_state

    def no_solver():
        raise AssertionError("the solver was loaded")

    monkeypatch.setattr(solve_cli, "_load_solver", no_solver)
    out = tmp_path / "o"
    rc, err = _solve(capsys, "microgravity-cell-dilute", items, out, "--start-from",
                     str(state_dir))
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("gasgrain: error: --start-from")
    assert key in lines[0] and not out.exists()


def test_start_from_a_folder_without_a_state_exits_2(capsys, tmp_path, monkeypatch):
    def no_solver():
        raise AssertionError("the solver was loaded")

    monkeypatch.setattr(solve_cli, "_load_solver", no_solver)
    rc, err = _solve(capsys, "microgravity-cell-dilute", (), tmp_path / "o", "--start-from",
                     str(tmp_path))
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "state.npz" in err


def test_carnahan_starling_cell_advice(capsys, tmp_path, tmp_path_factory):
    """Carnahan-Starling's g0 stays finite at packing: at nu_mean 0.3 the cell packs with it
    and Torquato's g0 is advised (and un-jams it); at nu_mean 0.4 the Torquato cell packs
    too (nu 0.638), so it is not advised there (the issue's finding)."""
    cs = ("material.g0=carnahan_starling",)
    _, fail, _ = _failure(capsys, tmp_path_factory, "microgravity-cell-1d",
                          cs + ("flow.nu_mean=0.3",))
    _check_advice_shape(fail)
    (a,) = [a for a in fail["advice"] if a["kind"] == "g0_torquato"]
    rc, err, out = _apply(capsys, tmp_path, "microgravity-cell-1d", cs + ("flow.nu_mean=0.3",),
                          a, "torquato")
    assert rc == 0, err
    summary = _json(out / "summary.json")
    assert summary["scene"]["material"]["g0"] == "torquato"
    assert not summary["validity"]["criteria"]["packing"]["violated"]
    _, dense, _ = _failure(capsys, tmp_path_factory, "microgravity-cell-1d", cs)
    _check_advice_shape(dense)
    assert "g0_torquato" not in [a["kind"] for a in dense["advice"]]
    assert dense["advice"][-1]["kind"] == "allow_packing"


def test_step_budget_advice_raises_max_steps(capsys, tmp_path, tmp_path_factory):
    """nu_mean 0.3 with 12 Newton steps: the residual is still falling geometrically when
    the budget runs out; the advised budget (more than 12) converges."""
    items = ("flow.nu_mean=0.3", "numerics.max_steps=12")
    _, fail, _ = _failure(capsys, tmp_path_factory, "microgravity-cell-1d", items)
    assert fail["mode"] == "step_budget"
    _check_advice_shape(fail)
    (a,) = [a for a in fail["advice"] if a["kind"] == "max_steps"]
    assert int(a["args"][1].split("=")[1]) > 12
    rc, err, out = _apply(capsys, tmp_path, "microgravity-cell-1d", items, a, "steps")
    assert rc == 0, err
    summary = _json(out / "summary.json")
    assert summary["newton_iterations"] > 12
    assert not summary["validity"]["criteria"]["packing"]["violated"]


# ---------------------------------------------------------------- the search, without solves


def _case(**kw):
    base = dict(mode="packing", stokes=50.0, nu_mean=0.4, g0="torquato", dry=False,
                gas_momentum=False, packing_limit=0.64)
    return AdviceCase(**{**base, **kw})


def test_search_gives_only_what_its_trials_confirm():
    """A made-up cell that un-jams only at St >= 100 and never by nu_mean: the advice is the
    first ladder value at or above 100 (2 x 50) and --allow-packing, nothing else."""
    tried = []

    def trial(items, start):
        tried.append(items)
        key, _, value = items[0].partition("=")
        ok = key == "flow.stokes" and float(value) >= 100
        return Trial(ok=True, packing=not ok, nu_max=0.63 if ok else 0.638, steps=9)

    advice = search_advice(_case(), trial)
    assert [a.kind for a in advice] == ["raise_stokes", "allow_packing"]
    assert advice[0].args() == ["--set", "flow.stokes=100"]
    assert ["flow.stokes=63"] in tried and ["flow.stokes=75"] in tried  # 1.25x, 1.5x first
    assert all(float(i[0].split("=")[1]) < 0.4 for i in tried if "nu_mean" in i[0])
    # a budget of 2 trials reaches neither 100 nor a nu_mean: only the flag is left
    tried.clear()
    assert [a.kind for a in search_advice(_case(max_trials=2), trial)] == ["allow_packing"]
    assert len(tried) == 2


def test_search_at_a_turning_point():
    """Above the last St reached (11.5) the first value that converges is 12 (rounded up);
    the gas momentum trial fails here, so it is not given; a dry cell gets no St advice."""
    def trial(items, start):
        key, _, value = items[0].partition("=")
        return Trial(ok=key == "flow.stokes" and float(value) >= 11.5, nu_max=0.07, steps=9)

    case = _case(mode="nonfinite", stokes=10.0, nu_mean=0.05, fold_stokes=11.5)
    advice = search_advice(case, trial)
    assert [(a.kind, a.set) for a in advice] == [("raise_stokes", ("flow.stokes=12",))]
    assert search_advice(_case(mode="nonfinite", stokes=10.0, fold_stokes=11.5, dry=True),
                         trial) == []


def test_search_for_a_neighbour_to_start_from():
    """The base scene does not converge cold here, the halfway point does, and the scene
    converges from its state: the advice solves the halfway point first."""
    def trial(items, start):
        if start is not None:
            return Trial(ok=start == "half", steps=5)
        return Trial(ok=items == ["material.e=0.775"], nu_max=0.6, steps=20,
                     state="half" if items == ["material.e=0.775"] else None)

    case = _case(mode="nonfinite", neighbours=(("material.e=0.95",), ("material.e=0.775",)),
                 start_dir="out-start")
    (a,) = search_advice(case, trial)
    assert a.kind == "start_from" and a.first == ("material.e=0.775",)
    assert a.first_args() == ["--set", "material.e=0.775", "--out", "out-start"]
    assert a.args() == ["--start-from", "out-start"]
    assert a.text.startswith("solve with --set material.e=0.775 --out out-start first")


def test_neighbour_items_take_the_parameters_back_to_the_base():
    from gasgrain.scenes import load_scene
    from gasgrain.scenes.couette.advice import neighbour_items

    base = load_scene("microgravity-cell-dry", list(SMALL))
    scene = load_scene("microgravity-cell-dry", [*SMALL, "material.e=0.6", "bumps.mu=0.3"])
    full, half = neighbour_items(scene, base)
    assert set(full) == {"material.e=0.95", "bumps.mu=0.1"}
    assert set(half) == {"material.e=0.775", "bumps.mu=0.2"}
    # another grid: no neighbour (its state could not start this solve)
    assert neighbour_items(scene, load_scene("microgravity-cell-dry", ["geometry.cells=16"])) \
        == ()
    assert neighbour_items(base, base) == ()


def test_python_solve_scene_starts_from_a_result(dilute_state):
    """``solve_scene(scene, initial=...)`` from a converged neighbour (a result, or the
    state.npz the CLI wrote): the same root in fewer steps; a state of another grid raises
    ValueError naming the key."""
    import gasgrain
    from gasgrain.scenes import load_scene
    from gasgrain.scenes.couette import solve_scene
    from gasgrain.scenes.couette.warmstart import load_state

    gasgrain.enable_float64()
    near = load_scene("microgravity-cell-dilute", [*SMALL, "flow.stokes=40"])
    cold = solve_scene(near)
    for initial in (solve_scene(load_scene("microgravity-cell-dilute", list(SMALL))),
                    load_state(dilute_state)):
        warm = solve_scene(near, initial=initial)
        assert warm.converged and warm.summary["initial_guess"]["guess"] == "given"
        assert warm.summary["newton_iterations"] < cold.summary["newton_iterations"]
        assert warm.profile["nu"] == pytest.approx(cold.profile["nu"], rel=1e-6)
    other = load_scene("microgravity-cell-dilute", ["geometry.cells=16"])
    with pytest.raises(ValueError, match="geometry.cells"):
        solve_scene(other, initial=load_state(dilute_state))
