"""A new user's outputs: the run record in every JSON, ``--version``, the strict float reader,
e_eff checked at scene load, ``riser``'s stdout and stderr, no raw numpy warning at extreme
sizes, and bad inputs of ``shear`` / ``riser`` rejected before anything is compiled.

Cheap by construction: the riser commands are numpy (plus the small EOS fit), ``shear`` runs
one point, and the one scene solve uses the 16-cell grid of the README tour test, so the
compiled programs are shared through the persistent cache.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

from gasgrain.cli._common import FloatTextError, parse_finite_float, parse_float
from gasgrain.cli._run import PROVENANCE_KEYS

from _harden import ROOT, assert_one_line, run_main


# --------------------------------------------------------------------------- inputs
def _points(path, n=600, size=(5.0, 20.0), diameter=None, seed=0):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, size[0], n), rng.uniform(0, size[1], n)
    head = "x,y" + (",diameter" if diameter else "")
    rows = [f"{float(a)!r},{float(b)!r}" + (f",{diameter!r}" if diameter else "")
            for a, b in zip(x, y)]
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    return path


def _velocities(path, n=300, seed=0):
    rng = np.random.default_rng(seed)
    vt, vz = rng.normal(0.0, 0.2, n), rng.normal(-0.3, 2.0, n)
    path.write_text("v_theta,v_z\n" + "\n".join(f"{float(a)!r},{float(b)!r}"
                                                 for a, b in zip(vt, vz)) + "\n")
    return path, vt, vz


# --------------------------------------------------------------------------- --version
def test_version_prints_the_installed_versions(capsys):
    from gasgrain.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out == f"gasgrain {metadata.version('gasgrain')} (jax {metadata.version('jax')})"


# --------------------------------------------------------------------------- provenance
def _check_provenance(doc, argv, started):
    assert list(doc)[:len(PROVENANCE_KEYS)] == list(PROVENANCE_KEYS)
    assert doc["gasgrain_version"] == metadata.version("gasgrain")
    assert doc["jax_version"] == metadata.version("jax")
    assert doc["command_line"] == ["gasgrain", *map(str, argv)]
    date = dt.datetime.fromisoformat(doc["date"])
    assert date.utcoffset() == dt.timedelta(0)  # UTC
    now = dt.datetime.now(dt.timezone.utc)
    assert started - dt.timedelta(seconds=2) <= date <= now


def _json_files(folder):
    files = sorted(folder.glob("*.json"))
    assert files, f"no JSON in {folder}"
    return {p.name: json.loads(p.read_text()) for p in files}


def test_every_json_of_shear_and_riser_carries_the_run_record(tmp_path):
    pts = _points(tmp_path / "pts.csv", diameter=0.3)
    samples, _, _ = _velocities(tmp_path / "v.csv")
    runs = {
        "eos": ["riser", "eos", "--g0", "cs"],
        "rdf": ["riser", "rdf", pts, "--width", "5", "--height", "20", "--temperature", "1.5"],
        "temperature": ["riser", "temperature", samples, "--bootstrap", "50"],
        "shear": ["shear", "--nu", "0.3", "--stokes", "10"],
    }
    for name, argv in runs.items():
        out = tmp_path / name
        argv = [*argv, "--out", out]
        started = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
        rc, _, err = run_main(argv)
        assert rc == 0, (name, err)
        for fname, doc in _json_files(out).items():
            _check_provenance(doc, argv, started)
            assert doc["resolved_scene"] is None, fname  # no scene behind these commands


def test_a_scene_run_records_its_overrides(tmp_path):
    out = tmp_path / "solve"
    argv = ["solve", "microgravity-cell-dilute", "--set", "geometry.cells=16",
            "--set", "flow.stokes=40", "--out", out]
    started = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
    rc, _, err = run_main(argv)
    assert rc == 0, err
    for fname, doc in _json_files(out).items():
        _check_provenance(doc, argv, started)
        scene = doc["resolved_scene"]
        assert scene["geometry"]["cells"] == 16 and scene["flow"]["stokes"] == 40.0, fname
        assert scene["flow"]["nu_mean"] == 0.05  # the scene's own value, not overridden


# --------------------------------------------------------------------------- strict floats
@pytest.mark.parametrize("text,value", [
    ("0.5", 0.5), ("-3", -3.0), (".25", 0.25), ("1e-4", 1e-4), ("2.", 2.0), (" 7 ", 7.0),
    ("1.7976931348623157e308", 1.7976931348623157e308),
    ("inf", math.inf), ("+inf", math.inf), ("-inf", -math.inf), ("INF", math.inf),
])
def test_parse_float_accepts_decimals_and_the_literal_inf(text, value):
    assert parse_float(text) == value


@pytest.mark.parametrize("text,words", [
    ("1e400", ("overflows", "only the literal inf")),
    ("-1e400", ("overflows",)),
    ("1.8e308", ("overflows",)),
    ("nan", ("nan",)), ("NaN", ("nan",)), ("-nan", ("nan",)),
    ("", ("empty",)), ("   ", ("empty",)),
    ("0x1p3", ("0x1p3",)), ("1_000", ("1_000",)), ("abc", ("abc",)), ("1e", ("'1e'",)),
])
def test_parse_float_rejects_with_one_line_naming_the_text(text, words):
    with pytest.raises(FloatTextError) as exc:
        parse_float(text)
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_inf_only_where_infinity_is_allowed():
    with pytest.raises(FloatTextError, match="finite"):
        parse_finite_float("inf")
    assert parse_finite_float("1e300") == 1e300


@pytest.mark.parametrize("argv,needles", [
    (["shear", "--stokes", "1e400"], ("--stokes", "1e400", "overflows")),
    (["shear", "--stokes", "nan"], ("--stokes", "nan")),
    (["shear", "--e", "0x1p-1"], ("--e", "0x1p-1")),
    (["shear", "--nu", "inf"], ("--nu",)),  # inf parses; the range (0, 0.6) rejects it
    (["riser", "rdf", "p.csv", "--width", "inf", "--height", "20"], ("--width", "inf")),
    (["riser", "eos", "--rho-s", "1e400"], ("--rho-s", "overflows")),
])
def test_cli_float_options_are_strict(tmp_path, argv, needles):
    rc, out, err = run_main([*argv, "--out", tmp_path / "o"], cwd=tmp_path)
    assert_one_line(rc, err, 2, *needles)
    assert out == "" and not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- e_eff
def test_friction_model_whose_e_eff_exceeds_one_is_rejected_at_scene_load():
    from gasgrain.closures.friction import E_EFF_FORMS
    from gasgrain.scenes.spec import Material, SceneError

    # second order: e - (pi/2) mu + (9/2) mu^2 = 0.95 - 0.785 + 1.125 = 1.29 at mu = 0.5
    assert E_EFF_FORMS["second_order"](0.95, 0.5) == pytest.approx(
        0.95 - math.pi / 4 + 4.5 * 0.25)
    with pytest.raises(SceneError) as exc:
        Material(e=0.95, mu_f=0.5, friction_model="second_order")
    msg = str(exc.value)
    for field in ("material.e", "material.mu_f", "material.friction_model", "1.29", "(0, 1]"):
        assert field in msg, msg
    # the same friction in the first-order model gives e_eff = 0.95 - pi/4 = 0.165: accepted
    assert Material(e=0.95, mu_f=0.5, friction_model="first_order").e_eff == pytest.approx(
        0.95 - math.pi / 4)
    # e = 1 without friction: e_eff = 1 exactly, the closed end of the range
    assert Material(e=1.0, mu_f=0.0, friction_model="second_order").e_eff == 1.0


def test_cli_rejects_e_eff_above_one(tmp_path):
    out = tmp_path / "o"
    rc, _, err = run_main(["solve", "microgravity-cell-1d", "--set", "material.mu_f=0.5",
                           "--set", "material.friction_model=second_order", "--out", out])
    assert_one_line(rc, err, 2, "material.mu_f", "e_eff=1.29")
    rc, _, err = run_main(["shear", "--friction", "0.5", "--friction-model", "second_order",
                           "--out", out])
    assert_one_line(rc, err, 2, "--friction", "e_eff=1.29")
    assert not out.exists()


# --------------------------------------------------------------------------- riser stdout
def test_riser_rdf_prints_one_summary_line_and_warns_on_stderr(tmp_path):
    out = tmp_path / "o"
    rc, stdout, err = run_main(["riser", "rdf", _points(tmp_path / "p.csv"), "--width", "5",
                                "--height", "20", "--out", out])
    assert rc == 0, err
    lines = stdout.strip().splitlines()
    assert len(lines) == 1 and "600 particles" in lines[0] and str(out) in lines[0]
    with pytest.raises(json.JSONDecodeError):
        json.loads(lines[0])
    # uniform random points have no contact peak: the warning goes to stderr, once
    assert [ln.startswith("gasgrain: warning: no contact peak") for ln in err.splitlines()
            if ln.strip()] == [True]


def test_riser_eos_warning_goes_to_stderr(tmp_path):
    rc, stdout, err = run_main(["riser", "eos", "--out", tmp_path / "o"])
    assert rc == 0, err
    assert len(stdout.strip().splitlines()) == 1 and "gasgrain: warning" not in stdout
    assert "gasgrain: warning: data reach only eps = 0.0855" in err


def test_bare_riser_prints_help_and_exits_0():
    rc, stdout, err = run_main(["riser"])
    assert rc == 0 and err == ""
    for sub in ("eos", "rdf", "temperature"):
        assert sub in stdout


def test_fig14_fit_is_extrapolated_only_to_positive_pressure():
    """The fitted curve of fig14: solid over the data's eps range, dashed beyond it, and no
    point at or past the first root of the fit (P <= 0), here y = (1 + 10 eps)(1 - 5 eps)
    with its root at eps = 0.2."""
    from gasgrain.cli.riser import _fit_segments

    class Fit:
        @staticmethod
        def predict(eps):
            eps = np.asarray(eps, dtype=float)
            return (1 + 10 * eps) * (1 - 5 * eps)

    pieces = _fit_segments(Fit(), 0.03, 0.09, 0.3)
    kinds = [k for k, _, _ in pieces]
    assert kinds == ["data", "extrapolation", "extrapolation"]
    (_, x_data, _), (_, x_low, y_low), (_, x_high, y_high) = pieces
    assert x_data[0] == 0.03 and x_data[-1] == 0.09
    assert x_low.max() <= 0.03 and x_high.min() >= 0.09
    assert np.all(y_low > 0) and np.all(y_high > 0)
    assert x_high.max() < 0.2 and x_high.max() > 0.2 - 0.3 / 199  # up to the last grid point
    # data that reach the top of the plot leave nothing to extrapolate above
    assert [k for k, _, _ in _fit_segments(Fit(), 0.03, 0.3, 0.3)] == ["data", "extrapolation"]


@pytest.fixture
def saved_figures(monkeypatch):
    """Every matplotlib figure a command saves, by file name, kept open for inspection."""
    from matplotlib.figure import Figure

    figures = {}
    real = Figure.savefig

    def record(self, fname, *args, **kwargs):
        figures[os.path.basename(str(fname))] = self
        return real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    return figures


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_riser_plots_label_axes_and_keep_legends_off_the_data(tmp_path, saved_figures):
    pts = _points(tmp_path / "p.csv", diameter=0.3)
    assert run_main(["riser", "eos", "--out", tmp_path / "eos"])[0] == 0
    assert run_main(["riser", "rdf", pts, "--width", "5", "--height", "20", "--temperature",
                     "1", "--out", tmp_path / "rdf"])[0] == 0
    assert {"fig13_temperature.png", "fig14_eos.png", "rdf.png"} <= set(saved_figures)
    for name in ("fig13_temperature.png", "fig14_eos.png", "rdf.png"):
        fig = saved_figures[name]
        for ax in fig.axes:
            assert ax.has_data(), name  # no empty panel
            assert ax.get_ylabel().strip(), name
        assert fig.axes[-1].get_xlabel().strip(), name
    # fig13: the legend lies outside the axes, so it covers no data point
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = saved_figures["fig13_temperature.png"]
    canvas = FigureCanvasAgg(fig)  # a closed figure: give it a canvas to lay it out again
    canvas.draw()
    (ax,) = fig.axes
    renderer = canvas.get_renderer()
    legend = ax.get_legend().get_window_extent(renderer)
    assert not _overlap(legend, ax.get_window_extent(renderer))
    # fig14: the extrapolated fit is a separate, differently drawn and labelled line
    (ax,) = saved_figures["fig14_eos.png"].axes
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert lines["fit (data range)"].get_linestyle() == "-"
    assert lines["fit, extrapolated"].get_linestyle() == "-."
    fit_color = lines["fit (data range)"].get_color()
    pieces = [ln for ln in ax.get_lines() if ln.get_color() == fit_color]
    assert len(pieces) == 3  # the data range and an extrapolation on either side
    for ln in pieces:
        y = np.asarray(ln.get_ydata(), dtype=float)
        assert np.all(y[np.isfinite(y)] > 0)  # never drawn at P <= 0
    # rdf: axis labels carry the length unit of the points (none given: said so)
    assert "length unit" in saved_figures["rdf.png"].axes[-1].get_xlabel()


def test_shear_plot_draws_the_promised_st_star_markers(tmp_path, saved_figures):
    out = tmp_path / "o"
    rc, _, err = run_main(["shear", "--nu", "0.1", "0.3", "--stokes", "1", "10", "100", "1000",
                           "inf", "--out", out])
    assert rc == 0, err
    doc = json.loads((out / "shear.json").read_text())
    inside = [p for p in doc["per_nu"] if p["stokes_star"] and 1 <= p["stokes_star"] <= 1000]
    assert len(inside) == 2  # St* ~ 30 for both (docs/physics.md §5.1)
    (ax,) = saved_figures["shear.png"].axes
    stars = [ln for ln in ax.get_lines() if ln.get_marker() == "*"]
    assert len(stars) == len(inside)
    for ln, p in zip(stars, inside):
        assert ln.get_xdata()[0] == pytest.approx(p["stokes_star"])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("St*" in t for t in labels) and any("dry limit" in t for t in labels)
    for label in (ax.get_xlabel(), ax.get_ylabel()):
        assert "(-)" in label and "_dgamma2" not in label  # physical, not a column name


def test_temperature_json_names_each_quantity_once(tmp_path):
    samples, vt, vz = _velocities(tmp_path / "v.csv")
    out = tmp_path / "o"
    rc, _, err = run_main(["riser", "temperature", samples, "--bootstrap", "0", "--out", out])
    assert rc == 0, err
    doc = json.loads((out / "temperature.json").read_text())
    assert set(doc["mean"]) == set(doc["sigma"]) == {"v_theta", "v_z"}
    assert doc["sigma"]["v_theta"] == pytest.approx(vt.std())
    assert doc["mean"]["v_z"] == pytest.approx(vz.mean())
    # theta is the granular temperature only: (2/3) sigma_theta^2 + (1/3) sigma_z^2 (P2 Eq. 2)
    assert doc["theta"] == pytest.approx((2 * vt.var() + vz.var()) / 3)
    assert doc["theta_stderr"] is None  # no bootstrap resamples
    assert {"theta", "mean", "sigma"} <= set(doc["quantities"])


# --------------------------------------------------------------------------- extreme sizes
@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1.0, 1e150, 1e300])
def test_rdf_at_any_window_scale_has_no_numpy_warning(tmp_path, scale):
    """g is scale free: the same points in any unit give the same g, and nothing overflows."""
    pts = _points(tmp_path / "p.csv", size=(5.0 * scale, 20.0 * scale))
    out = tmp_path / "o"
    rc, _, err = run_main(["riser", "rdf", pts, "--width", repr(5.0 * scale), "--height",
                           repr(20.0 * scale), "--out", out])
    assert rc == 0, err
    rows = [ln.split(",") for ln in (out / "rdf.csv").read_text().splitlines()
            if not ln.startswith("#")][1:]
    g = np.array([float(r[1]) for r in rows])
    ref = _reference_g(tmp_path)
    np.testing.assert_allclose(g, ref, rtol=1e-9, atol=1e-12)


_REF: dict = {}


def _reference_g(tmp_path):
    if "g" not in _REF:
        from gasgrain.riser.rdf import radial_distribution

        rng = np.random.default_rng(0)
        x, y = rng.uniform(0, 5.0, 600), rng.uniform(0, 20.0, 600)
        _REF["g"] = radial_distribution(x, y, 5.0, 20.0).g
    return _REF["g"]


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("extra,needles", [
    (["--width", "1e300", "--height", "20"], ("aspect ratio",)),
    (["--width", "1e300", "--height", "1e300"], ("span", "--width")),
    (["--width", "5", "--height", "20", "--dr", "1e-300"], ("--dr",)),
    (["--width", "5", "--height", "20", "--r-max", "1e-300"], ("--r-max",)),
    (["--width", "5", "--height", "20", "--temperature", "1e300"], ("--temperature",)),
    (["--width", "1e-300", "--height", "1e-300"], ("outside the window",)),
])
def test_rdf_extreme_sizes_are_input_errors(tmp_path, extra, needles):
    pts = _points(tmp_path / "p.csv")
    rc, _, err = run_main(["riser", "rdf", pts, *extra, "--out", tmp_path / "o"])
    assert_one_line(rc, err, 2, *needles)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_shear_extreme_inputs_exit_cleanly(tmp_path):
    """A finite St beyond 1e12 is an input error (dry to 10 digits: give inf); an extreme
    R_diss scale whose temperature underflows to 0 is a failed solve (exit 3), drawn without
    a numpy or matplotlib error."""
    rc, _, err = run_main(["shear", "--nu", "0.3", "--stokes", "1e13", "--out", tmp_path / "a"])
    assert_one_line(rc, err, 2, "--stokes", "1e+12", "inf")
    out = tmp_path / "b"
    rc, _, err = run_main(["shear", "--nu", "0.3", "--rdiss-scale", "1e300", "--stokes", "10",
                           "inf", "--out", out])
    assert_one_line(rc, err, 3, "1 simple-shear solve(s) did not converge")
    assert (out / "shear.png").stat().st_size > 0
    rows = [ln.split(",") for ln in (out / "shear.csv").read_text().splitlines()
            if not ln.startswith("#")][1:]
    assert [r[4] for r in rows] == ["10", "inf"]


# --------------------------------------------------------------------------- before any work
_PROBE = r"""
import contextlib, io, json, sys
import jax
from jax._src import dispatch
from gasgrain.cli.main import main

compiles = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: compiles.append(event) if event == dispatch.BACKEND_COMPILE_EVENT
    else None)
results = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    before = len(compiles)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main(argv)
    results.append({"rc": rc, "err": err.getvalue(), "compiles": len(compiles) - before})
print(json.dumps(results))
"""


def test_bad_shear_and_riser_inputs_compile_nothing_with_the_cache_off(tmp_path):
    """Each case in one fresh interpreter with GASGRAIN_NO_CACHE=1: exit 2, exactly one
    stderr line, no compile note and no XLA compilation (counted by jax.monitoring)."""
    pts = _points(tmp_path / "p.csv", diameter=0.3)
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("v_theta,v_z\n0.1,abc\n0.2,1.0\n")
    unit_csv = tmp_path / "unit.csv"
    unit_csv.write_text("eps,theta [K],P\n0.05,1,100\n0.06,1,120\n0.07,1,150\n0.08,1,170\n")
    mixed = tmp_path / "mixed.csv"
    mixed.write_text("x [mm],y [m]\n1,2\n")
    out = str(tmp_path / "o")
    cases = [
        (["shear", "--stokes", "1e400"], "--stokes"),                      # bad float
        (["shear", "--nu", "0.3", "--friction", "0.7"], "e_eff"),          # derived range
        (["shear", "--friction", "0.5", "--friction-model", "second_order"], "e_eff"),
        (["shear", "--eps-m", "2"], "--eps-m"),                            # out of range
        (["riser", "eos", "--e", "1.5"], "--e"),
        (["riser", "eos", "--data", str(unit_csv)], "[K]"),                # unit in header
        (["riser", "temperature", str(bad_csv)], "abc"),                   # bad CSV
        (["riser", "rdf", str(mixed), "--width", "5", "--height", "5"], "length unit"),
        (["riser", "rdf", str(pts), "--width", "5", "--height", "20", "--dr", "1"], "--dr"),
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", GASGRAIN_NO_CACHE="1")
    argvs = [[*argv, "--out", out] for argv, _ in cases]
    p = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argvs)], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    results = json.loads(p.stdout.strip().splitlines()[-1])
    for (argv, needle), res in zip(cases, results):
        lines = [ln for ln in res["err"].splitlines() if ln.strip()]
        assert res["rc"] == 2 and len(lines) == 1, (argv, res)
        assert lines[0].startswith("gasgrain: error:") and needle in lines[0], (argv, lines)
        assert "compiling" not in res["err"] and res["compiles"] == 0, (argv, res)
    assert not (tmp_path / "o").exists()


def test_the_compile_probe_sees_a_compilation(tmp_path):
    """The probe of the test above counts compilations: a good shear point compiles."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", GASGRAIN_NO_CACHE="1")
    argv = [["shear", "--nu", "0.3", "--stokes", "10", "--out", str(tmp_path / "o")]]
    p = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argv)], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    (res,) = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["rc"] == 0 and res["compiles"] > 0 and "compiling" in res["err"], res
