"""What a new user meets in ``gasgrain solve`` (issue 27): the geometry note printed once and
not counted as a violated criterion, the validity block logged on request, profile.csv with
the coordinate first and its units, honest plots (labels, colour bars, strips that match the
block, no empty panels), and ``gasgrain scenes`` marking the scenes that reach packing.

Real solves on small grids (16 cells, 16 x 6 in 2D), one per module fixture; the plot checks
inspect the matplotlib Figures built from them."""

from __future__ import annotations

import json
import logging

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gasgrain import enable_float64  # noqa: E402
from gasgrain.cli import plots  # noqa: E402
from gasgrain.cli.main import main  # noqa: E402
from gasgrain.cli.solve import PACKING_SCENES, PROFILE_COLUMNS  # noqa: E402
from gasgrain.scenes import builtin_scenes, load_scene  # noqa: E402
from gasgrain.scenes.validity import GEOMETRY_CRITERIA, LABELS  # noqa: E402

pytest.importorskip("gasgrain.scenes.couette", exc_type=ImportError)

SMALL_1D = ["geometry.cells=16"]
SMALL_2D = ["geometry.cells=16", "geometry.cells_z=6", "material.g0=carnahan_starling"]
RAW_NAMES = {"r_over_d", "z_over_d", "nu", "T_over_dU2", "sqrtT_over_dU", "us_over_dU",
             "ug_over_dU", "index 0", "index 1"}


def _sets(overrides):
    return [a for kv in overrides for a in ("--set", kv)]


def _cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def _table(path):
    """(comment lines, header, rows) of a CSV whose comment lines start with '#'."""
    lines = path.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    return comments, body[0].split(","), np.loadtxt(body[1:], delimiter=",", ndmin=2)


@pytest.fixture(scope="module")
def run1d(tmp_path_factory):
    """`gasgrain solve microgravity-cell-1d` on 16 cells, --allow-packing (it jams)."""
    out = tmp_path_factory.mktemp("solve1d") / "out"
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["solve", "microgravity-cell-1d", *_sets(SMALL_1D), "--allow-packing",
                   "--out", str(out)])
    return rc, err.getvalue(), out


@pytest.fixture(scope="module")
def solved2d():
    """The 2D cell on 16 x 6 with Carnahan-Starling (its outer layer reaches packing)."""
    from gasgrain.scenes.couette import solve_scene

    enable_float64()
    res = solve_scene(load_scene("microgravity-cell", SMALL_2D))
    assert res.converged
    return res


# ---------------------------------------------------------------- geometry note, warnings


def test_geometry_note_printed_once_not_a_violation(run1d):
    rc, err, out = run1d
    assert rc == 0
    notes = [ln for ln in err.splitlines() if ln.startswith("gasgrain: note:")]
    gap_notes = [ln for ln in notes if "gap/mean radius" in ln]
    assert len(gap_notes) == 1 and "0.0822" in gap_notes[0]  # 9 / 109.5
    warnings = [ln for ln in err.splitlines() if ln.startswith("gasgrain: warning:")]
    assert not any("gap/mean radius" in ln for ln in warnings)
    assert len(warnings) == len(set(warnings))  # each distinct line once
    summary = json.loads((out / "summary.json").read_text())
    v = summary["validity"]
    assert "gap_over_radius" not in v["violated"]
    assert not v["criteria"]["gap_over_radius"]["violated"]
    assert v["criteria"]["gap_over_radius"]["exceeded"]  # the information is kept
    assert len(v["geometry_notes"]) == 1 and summary["geometry_notes"] == v["geometry_notes"]
    assert len(warnings) == len(v["violated"]) and "packing" in v["violated"]


def test_packing_refusal_names_allow_packing(run1d, tmp_path, capsys):
    rc, _, err = _cli(capsys, "solve", "microgravity-cell-1d", *_sets(SMALL_1D),
                      "--out", str(tmp_path / "o"))
    assert rc == 3
    last = err.strip().splitlines()[-1]
    assert last.startswith("gasgrain: outside the theory:") and "--allow-packing" in last
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["failure.json"]


# ---------------------------------------------------------------- logging


def test_python_solve_logs_the_block_when_asked(run1d, caplog):
    from gasgrain.scenes.couette import solve_scene

    scene = load_scene("microgravity-cell-1d", SMALL_1D)
    with caplog.at_level(logging.INFO, logger="gasgrain"):
        quiet = solve_scene(scene)
    assert not [r for r in caplog.records if r.name == "gasgrain"]  # off by default
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="gasgrain"):
        res = solve_scene(scene, log_validity=True)
    block = res.validity.block
    assert block == quiet.validity.block and res.summary["validity"] is block
    warned = [r for r in caplog.records if r.name == "gasgrain" and r.levelno == logging.WARNING]
    noted = [r for r in caplog.records if r.name == "gasgrain" and r.levelno == logging.INFO]
    assert len(warned) == len(block["violated"]) >= 1
    assert [r.getMessage() for r in warned] == [f"{scene.name}: {w}" for w in block["warnings"]]
    assert any(r.getMessage().startswith(f"{scene.name}: packing") for r in warned)
    assert len(noted) == 1 and "gap/mean radius" in noted[0].getMessage()


# ---------------------------------------------------------------- profile.csv


def test_profile_csv_coordinate_first_with_units(run1d):
    _, _, out = run1d
    comments, header, rows = _table(out / "profile.csv")
    assert header == list(PROFILE_COLUMNS) and header[0] == "r_over_d"
    units = [c for c in comments if c.startswith("# units:")]
    assert len(units) == 1
    for col in header:
        assert f"{col} [" in units[0]
    assert "r_over_d [d]" in units[0] and "T_over_dU2 [dU^2]" in units[0]
    assert rows.shape == (16, len(header))
    r = rows[:, 0]
    assert np.all(np.diff(r) > 0) and 105.0 < r[0] and r[-1] < 114.0  # inside the bump planes
    np.testing.assert_allclose(rows[:, header.index("sqrtT_over_dU")] ** 2,
                               rows[:, header.index("T_over_dU2")], rtol=1e-8)
    assert not any("depth-averaged" in c for c in comments)  # a 1D cell


def test_2d_profile_csv_says_depth_averaged(solved2d, tmp_path, capsys):
    out = tmp_path / "two"
    rc, _, _ = _cli(capsys, "solve", "microgravity-cell", *_sets(SMALL_2D), "--allow-packing",
                    "--out", str(out))
    assert rc == 0
    comments, header, rows = _table(out / "profile.csv")
    assert header[0] == "r_over_d" and rows.shape[0] == 16
    assert any("depth-averaged" in c for c in comments)
    with np.load(out / "fields.npz") as f:  # the profile is the depth average of the maps
        np.testing.assert_allclose(rows[:, header.index("nu")], f["nu"].mean(axis=1),
                                   rtol=1e-8)


# ---------------------------------------------------------------- plots


def _check_labels(ax, x=True):
    """The y label (and the x label unless ``x`` is False: panels sharing the bottom
    panel's x axis) is present and a physical name, not a raw column name."""
    for text in (ax.get_xlabel(), ax.get_ylabel()) if x else (ax.get_ylabel(),):
        assert text.strip() and text.strip() not in RAW_NAMES, text


def _colorbar_axes(fig):
    return [ax for ax in fig.axes if hasattr(ax, "_colorbar")]


def test_fields_figure_labels_colourbars_no_empty_panels(solved2d):
    res = solved2d
    fig = plots.fields_figure(res.fields, validity=res.validity, title="t")
    cbars = _colorbar_axes(fig)
    maps = [ax for ax in fig.axes if ax not in cbars]
    expected = [k for k in ("sqrtT_over_dU", "nu", "us_over_dU", "ug_over_dU")
                if k in res.fields]
    assert len(maps) == len(expected) == 3 and len(cbars) == len(maps)
    for ax in maps:
        _check_labels(ax)
        assert ax.collections and ax.get_visible() and ax.axison  # no empty panel
        assert "z/d" in ax.get_ylabel() and "r/d" in ax.get_xlabel()
    for cax in cbars:
        label = cax._colorbar.ax.get_ylabel()
        assert label.strip() and label not in RAW_NAMES
    # the outlines: one per violated local criterion, in the figure legend
    violated = [n for n in ("packing", "dense_flow", "rdiss_fit_range", "local_stokes")
                if res.validity.block["criteria"][n]["violated"]]
    assert "packing" in violated
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [LABELS[n] for n in violated]
    plt.close(fig)


def test_profile_figure_strips_match_the_block(solved2d):
    res = solved2d
    block = res.validity.block
    fig = plots.profile_figure(res.profile, validity=res.validity,
                               planes=load_scene("microgravity-cell", SMALL_2D).bump_planes,
                               depth_averaged=True)
    data, strips = fig.axes[:3], fig.axes[3]
    assert len(fig.axes) == 4
    for ax in data:
        _check_labels(ax, x=False)
        assert "depth-averaged" in ax.get_ylabel() and ax.lines
    assert "r/d" in strips.get_xlabel()
    rows = [t.get_text() for t in strips.get_yticklabels()]
    notes = [n for n in GEOMETRY_CRITERIA if block["criteria"][n].get("exceeded")]
    assert rows == [LABELS[n] for n in block["violated"]] + [
        f"geometry note: {LABELS[n]}" for n in notes]
    bars = strips.collections
    assert len(bars) == len(rows)
    # one row each (no overlap, so no mixed colours); a local criterion's bars are its
    # r intervals
    centres = [float(np.mean(b.get_paths()[0].vertices[:, 1])) for b in bars]
    assert len(set(np.round(centres, 6))) == len(rows)
    for name, bar in zip(block["violated"], bars):
        if block["criteria"][name]["scope"] != "cell":
            continue
        spans = sorted((p.vertices[:, 0].min(), p.vertices[:, 0].max())
                       for p in bar.get_paths())
        want = block["criteria"][name]["r_intervals"]
        np.testing.assert_allclose(np.reshape(spans, (-1, 2)), np.reshape(want, (-1, 2)),
                                   rtol=1e-12)
    plt.close(fig)


def test_planar_profile_axis_is_not_r():
    x = np.linspace(0.1, 8.9, 12)
    prof = {"r_over_d": x, "nu": 0.3 + 0 * x, "T_over_dU2": 0.01 + 0 * x,
            "sqrtT_over_dU": 0.1 + 0 * x, "us_over_dU": 0.5 - x / 9}
    fig = plots.profile_figure(prof, planes=(0.0, 9.0), planar=True)
    label = fig.axes[-1].get_xlabel()
    assert "x/d" in label and "r/d" not in label and "bump plane" in label
    for ax in fig.axes:
        _check_labels(ax, x=ax is fig.axes[-1])
        assert "depth-averaged" not in ax.get_ylabel()
    plt.close(fig)
    fig = plots.profile_figure(prof)
    assert "r/d" in fig.axes[-1].get_xlabel()
    plt.close(fig)


# ---------------------------------------------------------------- gasgrain scenes


def test_scenes_marks_the_packing_scenes(capsys):
    rc, out, _ = _cli(capsys, "scenes")
    assert rc == 0
    lines = {ln.split()[0]: ln for ln in out.strip().splitlines()}
    assert set(lines) == set(builtin_scenes()) and set(PACKING_SCENES) <= set(lines)
    assert set(PACKING_SCENES) >= {"microgravity-cell-1d", "microgravity-cell-gas"}
    for name, line in lines.items():
        assert ("--allow-packing" in line) == (name in PACKING_SCENES), line
        if name in PACKING_SCENES:
            assert "jammed" in PACKING_SCENES[name] and "packing limit" in line


@pytest.mark.parametrize("name, overrides", [
    ("microgravity-cell-1d", []), ("microgravity-cell-dilute", []),
    ("microgravity-cell-1d", ["flow.nu_mean=0.3"])])
def test_packing_table_is_true_at_the_defaults(name, overrides):
    """The listing's mark is a recorded fact: a marked scene reaches packing at its defaults,
    an unmarked one does not, nor does the marked one at the nu_mean the mark suggests (one
    compiled 1D program for all three)."""
    from gasgrain.scenes.couette import solve_scene

    enable_float64()
    res = solve_scene(load_scene(name, overrides))
    assert res.converged
    marked = name in PACKING_SCENES and not overrides
    assert res.validity.packing_reached() == marked
    if overrides:
        assert "--set " + overrides[0] in PACKING_SCENES[name]
