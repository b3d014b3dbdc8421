"""``gasgrain figure fig2`` / ``fig3`` as a new user meets them: warnings once, validity per
case, jammed states refused (fig3) or flagged (fig2) and drawn dashed, inputs checked before
anything is compiled, bare ``gasgrain figure`` is help.

One fig2 sweep on a small 2D grid (16 x 6, dry and St = 50) and one 1D fig3 run (16 cells,
the grid of ``tests/inference/test_cli_inference.py``) feed the CLI checks; the plots are
checked on synthetic cases whose validity blocks come from :func:`gasgrain.scenes.validity.
assess` on fields built here (cells at nu = 0.636 >= 0.99 x 0.64 are at the packing limit).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from gasgrain.scenes import validity as V
from gasgrain.studies import fig2 as study
from _harden import read_table, run_main


SMALL_2D = ["--set", "geometry.cells=16", "--set", "geometry.cells_z=6"]
SMALL_1D = ["--set", "geometry.cells=16", "--set", "effects.bump_friction=false"]
R_IN, R_OUT = 105.0, 114.0
RAW_NAMES = ("r_over_d", "sqrtT_over_dU", "nu_mean")


def _run(*argv):
    rc, out, err = run_main(argv)
    assert "Traceback" not in out + err
    return rc, out, err


def _lines(text, prefix):
    return [line for line in text.splitlines() if line.startswith(prefix)]


def _x_range(patch):
    """(x0, x1) in data units of an axvspan (a Rectangle, or a Polygon in older matplotlib)."""
    if hasattr(patch, "get_width"):
        return patch.get_x(), patch.get_x() + patch.get_width()
    x = np.asarray(patch.get_xy())[:, 0]
    return x.min(), x.max()


# --------------------------------------------------------------------------- fig2 sweep
@pytest.fixture(scope="module")
def fig2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig2") / "out"
    rc, stdout, stderr = _run("figure", "fig2", *SMALL_2D, "--stokes", "inf", "--stokes", "50",
                              "--out", str(out))
    summary = json.loads((out / "summary.json").read_text()) if rc == 0 else None
    return SimpleNamespace(rc=rc, out=out, stdout=stdout, stderr=stderr, summary=summary)


def test_fig2_prints_each_distinct_warning_once(fig2_run):
    """One warning line per criterion violated in any case (not one per case), with the
    number of cases where it is more than one; the gap/radius ratio (a property of P1's
    annulus) one note, never a warning."""
    r = fig2_run
    assert r.rc == 0, r.stderr
    cases = r.summary["cases"]
    assert len(cases) == 2 and all(c["converged"] for c in cases)
    per_case = [set(c["validity"]["violated"]) - {"gap_over_radius"} for c in cases]
    criteria = set().union(*per_case)
    assert criteria, "the dense cell violates some criterion (dense flow at least)"
    warnings = _lines(r.stderr, "gasgrain: warning:")
    notes = _lines(r.stderr, "gasgrain: note:")
    assert len(warnings) == len(criteria)  # six cases x four criteria printed 24 lines before
    assert len(set(warnings)) == len(warnings)
    assert len(notes) == 1 and "1/15" in notes[0]
    assert not any("gap/mean radius" in w for w in warnings)
    assert len(r.stderr.strip().splitlines()) == len(warnings) + len(notes) + \
        len(_lines(r.stderr, "gasgrain: compiling"))
    for name in criteria:
        k = sum(name in s for s in per_case)
        if k > 1:
            assert sum(f"in {k} of 2 cases" in w for w in warnings) >= 1, (name, warnings)
    assert r.summary["warnings"] == [w.removeprefix("gasgrain: warning: ") for w in warnings]


def test_fig2_summary_has_a_validity_block_per_case(fig2_run):
    r = fig2_run
    assert r.rc == 0, r.stderr
    s = r.summary
    assert len(s["geometry_notes"]) == 1 and "1/15" in s["geometry_notes"][0]
    for c in s["cases"]:
        block = c["validity"]
        assert set(V.CRITERIA) <= set(block["criteria"])
        assert block["packing_limit"] == pytest.approx(0.64)
        jammed = block["criteria"]["packing"]["violated"]
        assert c["at_packing_limit"] is jammed
        assert (c["stokes"] in s["at_packing_limit"]) is jammed
        assert not any("gap/mean radius" in w for w in c["warnings"])
    # the dry cell has no gas: the gas criteria do not apply to it
    dry = s["cases"][0]
    assert dry["label"] == "dry"
    assert dry["validity"]["criteria"]["local_stokes"]["applies"] is False


def test_fig2_csv_says_depth_averaged_with_units(fig2_run):
    r = fig2_run
    assert r.rc == 0, r.stderr
    lines = (r.out / "fig2.csv").read_text().splitlines()
    comments = [line for line in lines if line.startswith("#")]
    assert any("depth-averaged" in line for line in comments)
    assert any(line.startswith("# units:") and "r_over_d [d]" in line for line in comments)
    header = next(line for line in lines if not line.startswith("#"))
    assert header.split(",")[:2] == ["stokes", "r_over_d"]
    t = read_table(r.out / "fig2.csv")
    assert sorted(set(t["stokes"].tolist())) == [50.0, math.inf]
    assert len(t) == 2 * 16


# --------------------------------------------------------------------------- plots
def _block(r, nu):
    """The validity block of a 1D cell with these solid fractions (T = 0.01 dU^2)."""
    f = V.CellFields(r=r, nu=nu, T=np.full(r.size, 0.01), volume=r)
    s = V.CellSettings(packing=0.64, g0="torquato", tau_s=450.0, gap_over_radius=9 / 109.5)
    return V.assess(f, s).block


def test_collapse_validity_one_line_per_criterion():
    """Three cases: dense flow (nu > 0.49) in all three over the same cells, packing
    (nu >= 0.6336) in one, nothing else but the geometry note. One line per criterion; the
    shared one says "in 3 of 3 cases" and quotes the case with the largest nu at equal
    fraction; the packing line names --allow-packing; the note once."""
    r = np.linspace(R_IN + 0.25, R_OUT - 0.25, 18)
    outer = r > 112.0
    blocks = [("A", _block(r, np.where(outer, 0.55, 0.3))),
              ("B", _block(r, np.where(outer, 0.636, 0.3))),
              ("C", _block(r, np.where(outer, 0.60, 0.3))),
              ("D", None)]  # not assessed (e.g. not converged): left out
    out = study.collapse_validity(blocks, "figX", packing_note="flagged")
    assert len(out["notes"]) == 1 and "1/15" in out["notes"][0]
    dense = [w for w in out["warnings"] if "dense flow" in w]
    packing = [w for w in out["warnings"] if "packing" in w and "dense flow" not in w]
    assert len(dense) == 1 and "in 3 of 3 cases (A, B, C)" in dense[0]
    assert "largest at B" in dense[0] and "0.636" in dense[0]
    assert len(packing) == 1 and packing[0].startswith("figX: B: ")
    assert "--allow-packing" in packing[0] and packing[0].endswith("; flagged")
    assert out["counts"]["dense_flow"] == 3 and out["counts"]["packing"] == 1
    assert len(out["warnings"]) == len(out["counts"])
    assert not any("1/15" in w for w in out["warnings"])


def _synthetic_fig2():
    r = np.linspace(R_IN + 0.25, R_OUT - 0.25, 18)  # dr = 0.5: faces at 105.0 ... 114.0
    prof = dict(r_over_d=r, sqrtT_over_dU=0.1 - 0.005 * (r - R_IN), nu=0 * r + 0.4,
                us_over_dU=0.5 - (r - R_IN) / 9.0)
    loose = np.full(r.size, 0.30)
    jam = np.where(r > 112.0, 0.636, 0.30)  # 0.636 >= 0.99 x 0.64: at the packing limit
    cases = [study.Fig2Case(math.inf, True, 5, prof, validity=_block(r, loose)),
             study.Fig2Case(100.0, True, 4, {**prof, "sqrtT_over_dU": 0.05 + 0 * r},
                            validity=_block(r, loose)),
             study.Fig2Case(40.0, True, 9, {**prof, "sqrtT_over_dU": 0.03 + 0 * r},
                            validity=_block(r, jam)),
             study.Fig2Case(30.0, False, 60, {})]
    scene = SimpleNamespace(bump_planes=(R_IN, R_OUT))
    return study.Fig2Result(scene=scene, cases=cases, slip_threshold=0.01, first_cell_over_d={})


def test_plot_fig2_draws_a_jammed_case_dashed_and_shades_its_layer(tmp_path):
    res = _synthetic_fig2()
    assert [c.at_packing_limit for c in res.cases] == [False, False, True, False]
    ax = study.plot_fig2(res, tmp_path / "f.png")
    curves = {line.get_label(): line for line in ax.get_lines() if len(line.get_xdata()) > 2}
    assert set(curves) == {"dry", "St = 100", "St = 40 (at packing limit)"}
    assert curves["St = 40 (at packing limit)"].get_linestyle() == "--"
    assert curves["dry"].get_linestyle() == "-" and curves["St = 100"].get_linestyle() == "-"
    # the jammed layer: one grey band over the cells with nu >= 0.6336 (r > 112: faces 112-114)
    bands = [p for p in ax.patches if p.get_label().startswith("jammed layer")]
    assert len(bands) == 1
    assert _x_range(bands[0]) == pytest.approx((112.0, 114.0))
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == [bands[0].get_label(), "dry", "St = 100", "St = 40 (at packing limit)"]
    assert "St = 40" in bands[0].get_label()
    for label in (ax.get_xlabel(), ax.get_ylabel()):
        assert label and not any(raw in label for raw in RAW_NAMES)
    assert "depth-averaged" in ax.get_ylabel() and "r / d" in ax.get_xlabel()
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_plot_fig2_without_a_jammed_case_has_no_band(tmp_path):
    res = _synthetic_fig2()
    res.cases = res.cases[:2]
    ax = study.plot_fig2(res)
    assert not [p for p in ax.patches if p.get_label().startswith("jammed")]
    assert all(line.get_linestyle() == "-" for line in ax.get_lines()
               if len(line.get_xdata()) > 2)


def test_plot_fig3_draws_a_jammed_case_dashed(tmp_path):
    from gasgrain.cli.figure import plot_fig3
    from inference.fig3 import Fig3Case

    r = np.linspace(R_IN + 0.25, R_OUT - 0.25, 18)
    y = 0.1 + 0 * r
    S = -np.linspace(0.1, 1.0, r.size)

    def case(nu, base, plus, minus):
        return Fig3Case(nu_mean=nu, delta=0.2, r_over_d=r, y=y, resolved_plus=0.21 * S,
                        resolved_minus=-0.19 * S, first_order_plus=0.2 * S,
                        first_order_minus=-0.2 * S, sensitivity=S, converged=True,
                        validity=base, resolved_validity={"plus": plus, "minus": minus})

    loose, jam = _block(r, np.full(r.size, 0.05)), _block(r, np.where(r > 112.0, 0.636, 0.3))
    cases = [case(0.05, loose, loose, loose), case(0.40, jam, jam, jam),
             case(0.30, loose, jam, loose)]  # only the re-solve at 1.2 R_diss jams
    assert [c.at_packing_limit for c in cases] == [False, True, True]
    assert [c.base_at_packing_limit for c in cases] == [False, True, False]
    axes = plot_fig3(cases, tmp_path / "f3.png", "t", depth_averaged=False)
    assert len(axes) == 3
    dashed = {0.05: (False, False), 0.40: (True, True), 0.30: (True, False)}  # (plus, minus)
    for ax, c in zip(axes, cases):
        resolved = [line for line in ax.get_lines() if line.get_label().startswith("re-solved")]
        first = [line for line in ax.get_lines() if line.get_label() == "first order"]
        assert len(resolved) == 2 and len(first) == 2
        assert all(line.get_linestyle() == ":" for line in first)
        for line, jammed in zip(resolved, dashed[c.nu_mean]):
            assert line.get_linestyle() == ("--" if jammed else "-")
            assert ("(at packing limit)" in line.get_label()) is jammed
        bands = [p for p in ax.patches if p.get_label().startswith("jammed layer")]
        assert len(bands) == int(c.at_packing_limit)
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend == [h.get_label() for h in ax.get_legend_handles_labels()[0]]
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert label and not any(raw in label for raw in RAW_NAMES)
    band = [p for p in axes[1].patches if p.get_label().startswith("jammed")][0]
    assert _x_range(band) == pytest.approx((112.0, 114.0))
    assert (tmp_path / "f3.png").read_bytes()[:4] == b"\x89PNG"


# --------------------------------------------------------------------------- fig3 (1D)
@pytest.fixture(scope="module")
def fig3_allowed(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig3") / "out"
    rc, stdout, stderr = _run("figure", "fig3", "--dimensions", "1", *SMALL_1D,
                              "--allow-packing", "--out", str(out))
    summary = json.loads((out / "summary.json").read_text()) if rc == 0 else None
    return SimpleNamespace(rc=rc, out=out, stdout=stdout, stderr=stderr, summary=summary)


def test_fig3_records_validity_per_case(fig3_allowed):
    r = fig3_allowed
    assert r.rc == 0, r.stderr
    s = r.summary
    assert [c["nu_mean"] for c in s["cases"]] == [0.05, 0.4]
    jammed = []
    for c in s["cases"]:
        blocks = {"base": c["validity"], **c["resolved_validity"]}
        assert set(blocks) == {"base", "plus", "minus"}
        states = [k for k, b in blocks.items() if b["criteria"]["packing"]["violated"]]
        assert c["packing_states"] == states and c["at_packing_limit"] is bool(states)
        if states:
            jammed.append(c["nu_mean"])
    assert s["at_packing_limit"] == jammed
    # the dense 1D cell jams against the outer wall (why `solve microgravity-cell-1d` exits 3)
    assert jammed == [0.4] and "base" in s["cases"][1]["packing_states"]
    assert s["base_at_packing_limit"] == [0.4]
    assert s["allow_packing"] is True
    assert len(_lines(r.stderr, "gasgrain: note:")) == 1
    packing = [w for w in _lines(r.stderr, "gasgrain: warning:") if "packing" in w]
    assert packing and all("--allow-packing" in w for w in packing)
    assert sorted(p.name for p in r.out.iterdir()) == ["fig3.csv", "fig3.png", "summary.json"]
    comments = [x for x in (r.out / "fig3.csv").read_text().splitlines() if x.startswith("#")]
    assert any("packing" in x for x in comments) and any("units" in x for x in comments)


def test_fig3_refuses_a_jammed_state_and_its_advice_works(fig3_allowed, tmp_path):
    """Without --allow-packing a jammed base state exits 3, failure.json only (an earlier
    run's files removed), one line naming --allow-packing; the suggestion to keep the cases
    that do not jam (--nu 0.05) then runs (exit 0)."""
    assert fig3_allowed.rc == 0, fig3_allowed.stderr
    out = tmp_path / "out"
    out.mkdir()
    (out / "fig3.png").write_bytes(b"stale")
    rc, stdout, stderr = _run("figure", "fig3", "--dimensions", "1", *SMALL_1D,
                              "--out", str(out))
    assert rc == 3
    lines = stderr.strip().splitlines()
    assert len(_lines(stderr, "gasgrain: outside the theory:")) == 1
    assert len(lines) == 1 + len(_lines(stderr, "gasgrain: compiling"))
    assert "--allow-packing" in lines[-1] and "nu_mean 0.4" in lines[-1]
    assert sorted(p.name for p in out.iterdir()) == ["failure.json"]
    f = json.loads((out / "failure.json").read_text())
    assert f["result"] == "packing_limit" and f["base_at_packing_limit"] == [0.4]
    assert [c["at_packing_limit"] for c in f["summary"]["cases"]] == [False, True]
    assert any("--nu 0.05" in s for s in f["suggestions"])
    rc, stdout, stderr = _run("figure", "fig3", "--dimensions", "1", *SMALL_1D, "--nu", "0.05",
                              "--out", str(out))
    assert rc == 0, stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["at_packing_limit"] == [] and not (out / "failure.json").exists()


# --------------------------------------------------------------------------- inputs
BAD_INPUT = [
    ["fig2", "--stokes", "1e400"],
    ["fig3", "--nu", "1e400"],
    ["fig3", "--nu", "0.9"],
    ["fig3", "--delta", "inf"],
    ["fig3", "--set", "effects.gas_dissipation=false"],
]


@pytest.mark.parametrize("argv", BAD_INPUT, ids=" ".join)
def test_bad_input_exits_2_before_any_compile(tmp_path, argv):
    """With the compilation cache off every program would compile and print the compile
    note: a bad input must exit 2 with exactly one stderr line, no note, no files."""
    env = dict(os.environ, GASGRAIN_NO_CACHE="1")
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "gasgrain.cli.main", "figure", *argv,
                        *(SMALL_2D if argv[0] == "fig2" else SMALL_1D), "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gasgrain: error:"), p.stderr
    assert "compiling" not in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_bare_figure_prints_help_and_exits_0():
    rc, stdout, stderr = _run("figure")
    assert rc == 0 and stderr == ""
    assert "fig2" in stdout and "fig3" in stdout and stdout.startswith("usage:")
    assert "%%" not in stdout
