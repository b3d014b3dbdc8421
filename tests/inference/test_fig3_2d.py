"""P1 Fig. 3 on the 2D (r, z) cell: first order vs re-solved, and the CLI's 2D default.

One small 2D cell (16 x 6, bump friction off) compiled once per module. The first-order
prediction ``+-delta S`` (S from the tangent solves at the 2D root) differs from the re-solved
relative variation by ``(S^2 + S_2 - S) delta^2 / 2 + O(delta^3)`` (inference.fig3), so halving
delta must divide the largest difference by about 4 -- a check that fails if S is wrong (an
error in S leaves an O(delta) difference: ratio 2) or if the re-solve is wrong.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gasgrain.cli.main import main
from gasgrain.scenes.couette import model_from_scene, params_from_scene
from gasgrain.scenes.spec import load_scene
from inference import fig3


GRID = ["geometry.cells=16", "geometry.cells_z=6", "effects.bump_friction=false",
        "numerics.tol=1e-12"]
NUS = (0.05, 0.40)


@pytest.fixture(scope="module")
def cases():
    sc = load_scene("microgravity-cell", GRID)
    model, params = model_from_scene(sc), params_from_scene(sc)
    assert model.dimensions == 2 and model.nz == 6
    return {d: fig3.fig3_cases(model, params, NUS, d) for d in (0.1, 0.05)}


def test_first_order_agrees_with_resolve_to_second_order_in_delta(cases):
    for k, nu in enumerate(NUS):
        big, small = cases[0.1][k], cases[0.05][k]
        assert big.converged and small.converged, nu
        ratio = big.max_abs_difference / small.max_abs_difference
        assert 3.5 < ratio < 4.6, (nu, ratio)
        # the response itself is first order: it halves with delta
        assert 1.8 < big.max_abs_variation / small.max_abs_variation < 2.2, nu
        assert big.max_abs_difference < 0.1 * big.max_abs_variation, nu


def test_location_of_the_largest_response(cases):
    for c in cases[0.1]:
        a = np.maximum(np.abs(c.resolved_plus), np.abs(c.resolved_minus))
        assert c.r_max_response == c.r_over_d[np.argmax(a)]
        assert 105.0 < c.r_max_response < 114.0
        s = c.summary()
        assert s["r_over_d_of_max_response"] == c.r_max_response
        assert max(abs(s["max_response_plus"]), abs(s["max_response_minus"])) == \
            pytest.approx(c.max_abs_variation)


def test_cli_fig3_defaults_to_the_2d_cell(cases, tmp_path, capsys):
    out = tmp_path / "fig3"
    sets = [a for kv in GRID for a in ("--set", kv)]
    rc = main(["figure", "fig3", *sets, "--delta", "0.1", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    # validity of every state; a re-solved state at the packing limit is flagged (the base
    # states do not jam here: a jammed base state exits 3 without --allow-packing)
    assert [c["validity"] is not None for c in s["cases"]] == [True, True]
    assert s["base_at_packing_limit"] == []
    assert s["at_packing_limit"] == [c["nu_mean"] for c in s["cases"] if c["packing_states"]]
    assert s["scene"] == "microgravity-cell" and s["dimensions"] == 2 and s["cells_z"] == 6
    assert s["stokes"] == 50.0
    for c, ref in zip(s["cases"], cases[0.1]):
        assert c["r_over_d_of_max_response"] == pytest.approx(ref.r_max_response)
        assert c["max_abs_relative_variation"] == pytest.approx(ref.max_abs_variation, rel=1e-8)
    assert (out / "fig3.png").exists() and (out / "fig3.csv").exists()
    assert "at r/d" in capsys.readouterr().out
