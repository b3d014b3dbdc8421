"""``gasgrain solve`` and the validity block, with a fake solver whose block is the real one
(:func:`gasgrain.scenes.validity.assess_scene` on a made-up profile): a state at the packing
limit exits 3 with the diagnosis and the block in failure.json (nothing else written), unless
``--allow-packing``; every violated criterion prints one warning line; plots are shaded.
The real solver's block is tested in tests/scenes/test_validity_cell.py."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

import gasgrain.cli.solve as solve_cli
from gasgrain.cli.main import main
from gasgrain.geometry import make_radial_grid
from gasgrain.scenes.validity import assess_scene


PNG = b"\x89PNG\r\n\x1a\n"


def _fake(scene):
    g = scene.geometry
    grid = make_radial_grid(g.kind, g.r_inner, g.r_outer, g.cells, g.stretch)
    r = grid.centres[1:-1]
    x = (r - g.r_inner) / (g.r_outer - g.r_inner)
    peak = 0.81 if scene.flow.nu_mean >= 0.3 else 2.0 * scene.flow.nu_mean  # at the outer wall
    nu = scene.flow.nu_mean * (1.0 + x**6 * (peak / scene.flow.nu_mean - 1.0))
    T = 0.02 * (1.0 - 0.9 * x)
    prof = {"r_over_d": r, "nu": nu, "T_over_dU2": T, "sqrtT_over_dU": np.sqrt(T),
            "us_over_dU": 0.5 - x}
    fields = None
    if g.dimensions == 2:
        z = (np.arange(g.cells_z) + 0.5) * g.depth / g.cells_z
        fields = {"r_over_d": r, "z_over_d": z, "nu": np.outer(nu, 1 + 0 * z),
                  "T_over_dU2": np.outer(T, 1 + 0 * z), "sqrtT_over_dU": np.outer(np.sqrt(T),
                                                                                 1 + 0 * z)}
    val = assess_scene(scene, prof, fields)
    summary = {"converged": True, "newton_iterations": 7, "residual_norm": 1e-12,
               "warnings": val.warnings, "validity": val.block}
    return SimpleNamespace(converged=True, profile=prof, fields=fields, summary=summary,
                           failure=None, validity=val)


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(solve_cli, "_load_solver", lambda: lambda scene, progress=False:
                        _fake(scene))


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def _warnings(err):
    return [ln for ln in err.splitlines() if ln.startswith("gasgrain: warning:")]


def test_packing_exits_3_with_the_diagnosis(tmp_path, capsys, fake):
    out = tmp_path / "cs"
    rc, _, err = _run(capsys, "solve", "microgravity-cell-1d", "--set",
                      "material.g0=carnahan_starling", "--out", str(out))
    assert rc == 3
    assert sorted(p.name for p in out.iterdir()) == ["failure.json"]
    fail = json.loads((out / "failure.json").read_text())
    assert fail["result"] == "packing_limit"
    crit = fail["validity"]["criteria"]["packing"]
    assert crit["violated"] and 0.75 < crit["worst"] < 0.81
    assert crit["where"]["r_over_d"][1] == pytest.approx(114.0)
    # a fake solver's result gets no tried advice (tests/scenes/test_advice.py): only the flag
    assert "jammed" in fail["diagnosis"] and fail["suggestions"][0].startswith("--allow-packing")
    assert fail["summary"]["converged"] is False and fail["summary"]["numerically_converged"]
    assert "gasgrain: outside the theory:" in err and f"{crit['worst']:.3f}" in err
    assert len(_warnings(err)) == len(fail["validity"]["violated"]) >= 2


def test_allow_packing_writes_the_solution_and_reports_it(tmp_path, capsys, fake):
    out = tmp_path / "cs"
    rc, _, err = _run(capsys, "solve", "microgravity-cell-1d", "--set",
                      "material.g0=carnahan_starling", "--allow-packing", "--out", str(out))
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["validity"]["criteria"]["packing"]["violated"]
    assert not summary["validity"]["valid"]
    assert len(_warnings(err)) == len(summary["validity"]["violated"])
    assert any(w.startswith("gasgrain: warning: packing") for w in _warnings(err))
    assert (out / "profile.png").read_bytes()[:8] == PNG


def test_dilute_scene_reports_no_packing(tmp_path, capsys, fake):
    out = tmp_path / "dilute"
    rc, _, err = _run(capsys, "solve", "microgravity-cell-dilute", "--out", str(out))
    assert rc == 0
    v = json.loads((out / "summary.json").read_text())["validity"]
    assert not v["criteria"]["packing"]["violated"]
    assert len(_warnings(err)) == len(v["violated"])


def test_2d_fields_plot_with_the_overlay(tmp_path, capsys, fake):
    out = tmp_path / "two"
    rc, _, _ = _run(capsys, "solve", "microgravity-cell", "--set", "geometry.cells=12",
                    "--set", "geometry.cells_z=4", "--allow-packing", "--out", str(out))
    assert rc == 0
    assert (out / "fields.png").read_bytes()[:8] == PNG
    v = json.loads((out / "summary.json").read_text())["validity"]
    assert v["criteria"]["dense_flow"]["where"]["z_over_d"] == pytest.approx([0.0, 10.0])
