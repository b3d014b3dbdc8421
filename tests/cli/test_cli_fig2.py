"""``gasgrain figure fig2`` (P1 Fig. 2 in the 2D cell), in-process, and its study module.

One real sweep on a tiny grid (8 x 4 cells, St = inf and 100: two model structures to compile,
about 40 s) feeds the output and physics checks; the slip analysis, the St list and the plot
layout are checked on synthetic inputs with answers worked out here; bad input exits 2 before
any solve and writes nothing.
"""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from gasgrain.studies import fig2 as study
from _harden import read_table, run_main


PNG = b"\x89PNG\r\n\x1a\n"
COLUMNS = ["stokes", "r_over_d", "sqrtT_over_dU", "nu", "us_over_dU", "ug_over_dU",
           "ug_minus_us_max_over_dU"]
R_IN, R_OUT = 105.0, 114.0  # P1 Fig. 2 caption: bump centres at 105d and 114d
TINY = ["--set", "geometry.cells=8", "--set", "geometry.cells_z=4"]


def _run(*argv):
    rc, out, err = run_main(argv)
    assert "Traceback" not in out + err
    return rc, out, err


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig2") / "out"
    rc, stdout, stderr = _run("figure", "fig2", *TINY, "--stokes", "100", "--stokes", "inf",
                              "--out", str(out))
    table = read_table(out / "fig2.csv") if rc == 0 else None
    return SimpleNamespace(rc=rc, out=out, stdout=stdout, stderr=stderr, table=table)


def _rows(sweep, stokes):
    t = sweep.table
    return t[t["stokes"] == stokes]


# --------------------------------------------------------------------------- real sweep
def test_fig2_writes_csv_png_summary(sweep):
    assert sweep.rc == 0, sweep.stderr
    assert sorted(p.name for p in sweep.out.iterdir()) == ["fig2.csv", "fig2.png",
                                                           "summary.json"]
    assert (sweep.out / "fig2.png").read_bytes()[:8] == PNG
    header = next(line for line in (sweep.out / "fig2.csv").read_text().splitlines()
                  if not line.startswith("#"))
    assert header.split(",") == COLUMNS
    assert sorted(set(sweep.table["stokes"].tolist())) == [100.0, math.inf]
    assert len(_rows(sweep, math.inf)) == len(_rows(sweep, 100.0)) == 8
    s = json.loads((sweep.out / "summary.json").read_text())
    assert s["bump_planes_r_over_d"] == [R_IN, R_OUT]
    assert [c["label"] for c in s["cases"]] == ["dry", "St = 100"]  # dry first, then down
    for c in s["cases"]:
        assert c["converged"] is True and c["newton_iterations"] > 0
        # the validity block of each St; gap/radius (9/109.5 > 1/15) a note of the geometry
        assert set(c["validity"]["criteria"]) >= {"packing", "dense_flow", "gap_over_radius"}
        assert not any("gap/mean radius" in w for w in c["warnings"])
    assert len(s["geometry_notes"]) == 1 and "1/15" in s["geometry_notes"][0]
    assert all(w in sweep.stderr for w in s["warnings"])  # each on stderr, once
    slip = s["cases"][1]["slip"]
    for key in ("max_over_dU", "at_r_over_d", "at_z_over_d", "at_distance_from_boundary_over_d",
                "at_nearest_boundary", "layer_width_over_d", "threshold_over_dU"):
        assert key in slip
    assert "dry" in sweep.stdout and "100" in sweep.stdout


def test_fig2_profiles_are_physical(sweep):
    """sqrt(T) > 0 and finite; depth-averaged u_s falls from the inner wall (+dU/2) to the
    outer (-dU/2) and slips at both (|u_s| < dU/2); the gas, driven only by the walls and drag,
    stays between the wall speeds (maximum principle)."""
    assert sweep.rc == 0, sweep.stderr
    for St in (math.inf, 100.0):
        t = _rows(sweep, St)
        assert np.all(np.isfinite(t["sqrtT_over_dU"])) and np.all(t["sqrtT_over_dU"] > 0)
        assert np.all(np.diff(t["r_over_d"]) > 0)
        assert np.all((t["r_over_d"] > R_IN) & (t["r_over_d"] < R_OUT))
        us = t["us_over_dU"]
        assert np.all(np.diff(us) < 0) and us[0] > 0 > us[-1]
        assert np.all(np.abs(us) < 0.5)
    ug = _rows(sweep, 100.0)["ug_over_dU"]
    assert np.all(np.abs(ug) <= 0.5 + 1e-9)


def test_fig2_gas_slip_and_dissipation(sweep):
    """The dry cell has no gas (gas columns nan, no slip analysis); with gas the slip is
    finite, the summary's maximum is the CSV's, and, as P1 reports, it is small (< 1 % of dU)
    farther than 2 d from the bump planes and largest within 1 d of a boundary. The viscous gas
    dissipation 3 nu T R_diss / tau_s (P1 Eqs. 7-8) cools the dense outer half."""
    assert sweep.rc == 0, sweep.stderr
    dry, wet = _rows(sweep, math.inf), _rows(sweep, 100.0)
    assert np.all(np.isnan(dry["ug_over_dU"])) and np.all(np.isnan(dry["ug_minus_us_max_over_dU"]))
    s = json.loads((sweep.out / "summary.json").read_text())
    assert s["cases"][0]["slip"] is None
    slip = wet["ug_minus_us_max_over_dU"]
    assert np.all(np.isfinite(slip)) and np.all(slip >= 0)
    wet_slip = s["cases"][1]["slip"]
    np.testing.assert_allclose(wet_slip["max_over_dU"], slip.max(), rtol=1e-8)
    core = (wet["r_over_d"] > R_IN + 2.0) & (wet["r_over_d"] < R_OUT - 2.0)
    assert core.any() and np.all(slip[core] < 0.01)
    assert wet_slip["at_distance_from_boundary_over_d"] <= 1.0
    outer = dry["r_over_d"] > 0.5 * (R_IN + R_OUT)
    assert wet["sqrtT_over_dU"][outer].mean() < dry["sqrtT_over_dU"][outer].mean()


def test_fig2_reports_a_jammed_stokes_number(sweep, tmp_path):
    """At nu_mean 0.40 the dense outer layer jams at low St (README: below about 40; St = 10
    here): that St is reported (table, stderr, summary) and left out of the CSV; exit 0.
    Uses the ``sweep`` fixture only so that the 8 x 4 model is compiled already."""
    out = tmp_path / "out"
    rc, stdout, stderr = _run("figure", "fig2", *TINY, "--stokes", "100", "--stokes", "10",
                              "--out", str(out))
    assert rc == 0, stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["not_converged"] == [10.0]
    assert [c["converged"] for c in s["cases"]] == [True, False]
    assert any(line.split()[:2] == ["10", "NO"] for line in stdout.splitlines())
    assert "St = 10 did not converge" in stderr
    t = read_table(out / "fig2.csv")
    assert set(t["stokes"].tolist()) == {100.0}


def test_fig2_none_converged_exits_3_with_summary_only(sweep, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "fig2.csv").write_text("stale\n")  # from an earlier run: must not survive
    rc, stdout, stderr = _run("figure", "fig2", *TINY, "--stokes", "10", "--out", str(out))
    assert rc == 3
    assert stderr.startswith("gasgrain: not converged:") and len(stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    s = json.loads((out / "summary.json").read_text())
    assert s["not_converged"] == [10.0] and s["cases"][0]["converged"] is False


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("argv", [
    ["--stokes", "-1"], ["--stokes", "0"], ["--stokes", "abc"], ["--stokes", "nan"],
    ["--scene", "planar-couette"], ["--scene", "microgravity-cell-dry"],
    ["--scene", "no-such-scene"], ["--set", "geometry.dimensions=1"],
    ["--set", "flow.stokes=50"], ["--slip-threshold", "2"],
])
def test_fig2_bad_input_exits_2_and_writes_nothing(tmp_path, argv):
    out = tmp_path / "out"
    rc, stdout, stderr = _run("figure", "fig2", *TINY, *argv, "--out", str(out))
    assert rc == 2
    assert stderr.startswith("gasgrain: error:") and len(stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- study pieces
def test_check_stokes_orders_from_dry_down():
    assert study.check_stokes([50, "inf", 100.0, 50]) == (math.inf, 100.0, 50.0)
    for bad in ([], [0.0], [-3.0], [math.nan], ["x"]):
        with pytest.raises(ValueError):
            study.check_stokes(bad)


def test_slip_analysis_layer_width():
    """s = 0.1 exp(-delta / 0.3) plus a spike of 0.5 at one cell; with s* = 0.01 the layer is
    the cells with delta <= 0.3 ln 10 = 0.69: delta = 0.25 (first radial cells) and 0.625
    (first z cells) on this grid, so w = 0.625, set by the side walls."""
    r = R_IN + 0.25 + 0.5 * np.arange(18)  # dr = 0.5 between the bump planes
    z = 0.625 + 1.25 * np.arange(8)  # dz = 1.25 over H = 10
    delta = np.array([[min(ri - R_IN, R_OUT - ri, zj, 10.0 - zj) for zj in z] for ri in r])
    s = 0.1 * np.exp(-delta / 0.3)
    s[0, 4] = 0.5  # r = 105.25, z = 5.625: 0.25 from the inner bumps
    fields = dict(r_over_d=r, z_over_d=z, us_over_dU=np.zeros_like(s), ug_over_dU=-s)
    a = study.slip_analysis(fields, (R_IN, R_OUT), 10.0, 0.01)
    assert a.max_over_dU == pytest.approx(0.5)
    assert (a.r_over_d, a.z_over_d) == pytest.approx((105.25, 5.625))
    assert a.distance_over_d == pytest.approx(0.25) and a.nearest_boundary == "inner_bumps"
    assert a.layer_width_over_d == pytest.approx(0.625)
    assert a.layer_width_by_boundary == pytest.approx(dict(
        inner_bumps=0.25, outer_bumps=0.25, side_wall_z0=0.625, side_wall_zH=0.625))
    np.testing.assert_allclose(a.max_over_z, s.max(axis=1))
    quiet = study.slip_analysis({**fields, "ug_over_dU": 0.001 * s}, (R_IN, R_OUT), 10.0)
    assert quiet.layer_width_over_d == 0.0
    assert study.slip_analysis({k: v for k, v in fields.items() if k != "ug_over_dU"},
                               (R_IN, R_OUT), 10.0) is None


def test_plot_has_p1_layout(tmp_path):
    """Outer bumps (114d) left, inner (105d) right, both planes marked, legend 'dry'/'St = …'."""
    r = np.linspace(R_IN + 0.5, R_OUT - 0.5, 9)
    prof = dict(r_over_d=r, sqrtT_over_dU=0.1 - 0.005 * (r - R_IN), nu=0 * r + 0.4,
                us_over_dU=0.5 - (r - R_IN) / 9.0)
    scene = SimpleNamespace(bump_planes=(R_IN, R_OUT))
    cases = [study.Fig2Case(math.inf, True, 5, prof),
             study.Fig2Case(100.0, True, 4, {**prof, "sqrtT_over_dU": 0.9 * prof["sqrtT_over_dU"]}),
             study.Fig2Case(30.0, False, 60, {})]
    res = study.Fig2Result(scene=scene, cases=cases, slip_threshold=0.01, first_cell_over_d={})
    ax = study.plot_fig2(res, tmp_path / "f.png")
    assert ax.get_xlim() == pytest.approx((R_OUT, R_IN)) and ax.xaxis_inverted()
    vertical = {line.get_xdata()[0] for line in ax.get_lines() if len(set(line.get_xdata())) == 1}
    assert {R_IN, R_OUT} <= vertical
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["dry", "St = 100"]
    assert (tmp_path / "f.png").read_bytes()[:8] == PNG
