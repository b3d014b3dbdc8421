"""The validity block of real cell solutions (1D and 2D) and what a user gets at the packing
limit: a dense Carnahan-Starling cell (P1's g0, nu runs past 0.64) reports the packing
violation in ``summary["validity"]`` and the CLI exits 3 with it in failure.json; the dilute
cell reports none. One compiled 1D model (CS, 24 cells) serves both operating points (nu_mean
is traced; CS equals the built-in Torquato g0 below nu = 0.49, so the dilute scene is itself);
the 2D check reuses the cheap 16 x 8 structure of tests/scenes/test_couette2d.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

import gasgrain
from gasgrain.cli.main import main
from gasgrain.geometry import make_radial_grid
from gasgrain.scenes.couette import solve_scene
from gasgrain.scenes.spec import load_scene
from gasgrain.scenes.validity import CRITERIA


CS = ["material.g0=carnahan_starling", "geometry.cells=24"]


@pytest.fixture(scope="module", autouse=True)
def _x64():
    gasgrain.enable_float64()


@pytest.fixture(scope="module")
def dense():
    return solve_scene(load_scene("microgravity-cell-1d", CS))


def _volume_fraction(scene, mask):
    g = scene.geometry
    vol = make_radial_grid(g.kind, g.r_inner, g.r_outer, g.cells, g.stretch).volumes
    return float(vol[mask].sum() / vol.sum())


def test_dense_cs_cell_reports_the_packing_violation(dense):
    assert dense.converged  # Newton converged: the state is a root, outside the theory
    v = dense.summary["validity"]
    assert set(v["criteria"]) == set(CRITERIA) and not v["valid"]
    nu = dense.profile["nu"]
    assert nu.max() > 0.64  # CS is finite at packing, so nu runs past it
    e = v["criteria"]["packing"]
    assert e["violated"] and e["worst"] == pytest.approx(nu.max())
    # fraction and place from the profile itself, independently of the block's code path
    sc = load_scene("microgravity-cell-1d", CS)
    assert e["fraction"] == pytest.approx(_volume_fraction(sc, nu >= 0.64 * 0.99), rel=1e-12)
    assert e["where"]["r_over_d"][1] == pytest.approx(114.0)  # the outer bumps
    assert dense.validity.packing_reached()
    for name in ("dense_flow", "rdiss_fit_range"):
        assert v["criteria"][name]["violated"], name
    assert v["criteria"]["gap_over_radius"]["exceeded"] and len(v["geometry_notes"]) == 1
    assert dense.summary["warnings"] == v["warnings"]
    assert len(v["warnings"]) == len(v["violated"])
    json.dumps(v)


def test_the_drivers_block_equals_one_computed_from_the_scene(dense):
    """The driver takes R_diss for the validity checks from its compiled post-processing
    (no eager JAX); the same criteria follow from the scene and the profile alone, with R_diss
    evaluated here (the dense cell violates ``rdiss_fit_range``, so R_diss matters). The
    wall criterion is left out: it needs the wall slip, which the profile does not hold."""
    from gasgrain.scenes.validity import assess_scene

    ref = assess_scene(load_scene("microgravity-cell-1d", CS), dense.profile).block
    mine = dense.summary["validity"]
    assert mine["criteria"]["rdiss_fit_range"]["violated"]

    def cell(block):
        return {n: v for n, v in block["criteria"].items() if n != "small_slip_wall"}

    assert json.dumps(cell(mine), sort_keys=True) == json.dumps(cell(ref), sort_keys=True)


def test_dilute_cell_reports_no_packing(dense):
    res = solve_scene(load_scene("microgravity-cell-dilute", CS))
    v = res.summary["validity"]
    assert res.converged and res.profile["nu"].max() < 0.1
    for name in ("packing", "dense_flow", "rdiss_fit_range", "local_stokes", "cell_stokes",
                 "small_slip_wall"):
        assert not v["criteria"][name]["violated"], name
    assert v["violated"] == [] and v["valid"]  # P1's cell's 9 / 109.5 > 1/15 is a note
    assert v["criteria"]["gap_over_radius"]["exceeded"] and len(v["geometry_notes"]) == 1


def test_cli_exits_3_at_the_packing_limit(dense, tmp_path, capsys):
    out = tmp_path / "cs"
    rc = main(["solve", "microgravity-cell-1d", *[a for kv in CS for a in ("--set", kv)],
               "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 3 and "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == ["failure.json"]
    fail = json.loads((out / "failure.json").read_text())
    assert fail["validity"]["criteria"]["packing"]["violated"]
    assert fail["validity"]["criteria"]["packing"]["worst"] == pytest.approx(
        dense.profile["nu"].max(), rel=1e-9)
    warn = [ln for ln in err.splitlines() if ln.startswith("gasgrain: warning:")]
    assert len(warn) == len(fail["validity"]["violated"])
    rc = main(["solve", "microgravity-cell-1d", *[a for kv in CS for a in ("--set", kv)],
               "--allow-packing", "--out", str(out)])
    capsys.readouterr()
    assert rc == 0 and (out / "profile.csv").is_file() and not (out / "failure.json").exists()


def test_2d_block_matches_the_fields():
    sc = load_scene("microgravity-cell", ["flow.stokes=inf", "effects.bump_friction=false",
                                          "geometry.dimensions=2", "geometry.cells=16",
                                          "geometry.cells_z=8"])
    res = solve_scene(sc)
    assert res.converged
    v = res.summary["validity"]
    nu = res.fields["nu"]
    assert nu.shape == (16, 8) and res.validity.masks["dense_flow"].shape == (16, 8)
    e = v["criteria"]["dense_flow"]
    mask = nu > 0.49
    g = sc.geometry
    vol = make_radial_grid(g.kind, g.r_inner, g.r_outer, g.cells, g.stretch).volumes
    want = float((vol[:, None] * mask).sum() / (vol.sum() * nu.shape[1]))
    assert e["violated"] == bool(mask.any())
    assert e["fraction"] == pytest.approx(want, rel=1e-12)
    if mask.any():
        assert "z_over_d" in e["where"]
    assert not v["criteria"]["local_stokes"]["applies"]  # dry
    assert v["criteria"]["packing"]["violated"] == bool((nu >= 0.99 * 0.64).any())
