"""``gasgrain scenes`` / ``gasgrain solve`` plumbing, in-process, with a fake solver.

The fake replaces :func:`gasgrain.cli.solve._load_solver` (not the Couette module), so these
tests check the CLI alone and keep working whatever the real solver does.
"""

import json
import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

import gasgrain.cli.solve as solve_cli
from gasgrain.cli.main import main
from gasgrain.scenes import builtin_scenes, load_scene, scene_to_dict


PNG = b"\x89PNG\r\n\x1a\n"


def _fake_result(scene, converged=True, nonfinite=False):
    a, b = scene.bump_planes
    r = np.linspace(a + 0.5, b - 0.5, 12)
    x = (r - a) / (b - a)
    T = 0.05 + 0.02 * np.cos(np.pi * x)
    profile = {
        "r_over_d": r, "nu": 0.4 + 0.01 * x, "T_over_dU2": T, "sqrtT_over_dU": np.sqrt(T),
        "us_over_dU": 0.5 - x,
    }
    if scene.effects.gas_momentum:
        profile["ug_over_dU"] = 0.45 - 0.9 * x
    if nonfinite:
        profile["nu"] = profile["nu"].copy()
        profile["nu"][3] = np.nan
    fields = None
    if scene.geometry.dimensions == 2:
        z = np.linspace(0.0, scene.geometry.depth, 5)
        fields = {"r_over_d": r, "z_over_d": z, "nu": np.outer(profile["nu"], 1 + 0 * z),
                  "T_over_dU2": np.outer(T, 1 + z / 10)}
    summary = {"converged": converged, "newton_iterations": 7 if converged else 60,
               "residual_norm": 1e-12 if converged else 0.3,
               "stokes": scene.flow.stokes if math.isfinite(scene.flow.stokes) else "inf",
               "gap_over_radius": scene.gap_over_radius, "warnings": ["a validity warning"],
               "balances": {"torque_imbalance_rel": 1e-15}, "timing": {"compile_s": 0.1,
                                                                        "solve_s": 0.01}}
    failure = None if converged else {
        "residual_history": [1.0, 0.5, 0.3], "dominant_equation": "energy",
        "dominant_location_r_over_d": a, "suggestions": ["raise numerics.max_steps"]}
    return SimpleNamespace(converged=converged, profile=profile if converged else {},
                           summary=summary, failure=failure, fields=fields)


@pytest.fixture
def fake(monkeypatch):
    calls = []
    state = {"converged": True, "nonfinite": False, "raise": None}

    def solve_scene(scene, progress=False):
        calls.append((scene, progress))
        if state["raise"]:
            raise state["raise"]
        return _fake_result(scene, state["converged"], state["nonfinite"])

    monkeypatch.setattr(solve_cli, "_load_solver", lambda: solve_scene)
    return SimpleNamespace(calls=calls, state=state)


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def _read_profile(path):
    """Header and rows of profile.csv, skipping its ``#`` comment lines."""
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return lines[0].split(","), np.loadtxt(lines[1:], delimiter=",", ndmin=2)


def _leftovers(root):
    return sorted(p.name for p in root.rglob("*"))


# ---------------------------------------------------------------- gasgrain scenes


def test_scenes_lists_builtins_one_line_each(capsys):
    rc, out, _ = _run(capsys, "scenes")
    assert rc == 0
    lines = out.strip().splitlines()
    names = builtin_scenes()
    assert len(lines) == len(names)
    for line, (name, description) in zip(lines, names.items()):
        assert line.startswith(name) and description in line
    assert "microgravity-cell-1d" in names and "planar-couette" in names


def test_scenes_show_and_keys(capsys):
    rc, out, _ = _run(capsys, "scenes", "--show", "planar-couette")
    assert rc == 0 and tomllib.loads(out) == scene_to_dict(load_scene("planar-couette"))
    rc, out, _ = _run(capsys, "scenes", "--keys")
    assert rc == 0 and "material.e " in out and "(0, 0.6)" in out
    rc, _, err = _run(capsys, "scenes", "--show", "nope")
    assert rc == 2 and "unknown scene 'nope'" in err


# ---------------------------------------------------------------- success


def test_solve_writes_profile_summary_plot(tmp_path, capsys, fake):
    out = tmp_path / "run"
    rc, stdout, err = _run(capsys, "solve", "microgravity-cell-1d", "--set", "material.e=0.9",
                           "--set", "flow.stokes=20", "--out", str(out))
    assert rc == 0
    scene, progress = fake.calls[0]
    assert progress is True and scene.material.e == 0.9 and scene.flow.stokes == 20.0
    assert sorted(p.name for p in out.iterdir()) == ["profile.csv", "profile.png",
                                                     "summary.json"]
    expected = _fake_result(scene).profile
    header, data = _read_profile(out / "profile.csv")
    assert header == ["r_over_d", "nu", "T_over_dU2", "sqrtT_over_dU", "us_over_dU"]
    for j, name in enumerate(header):
        np.testing.assert_allclose(data[:, j], expected[name], rtol=1e-9, atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is True and summary["newton_iterations"] == 7
    assert summary["scene"] == scene_to_dict(scene)
    assert (out / "profile.png").read_bytes()[:8] == PNG
    assert "converged in 7 Newton iterations" in stdout
    assert "warning: a validity warning" in err
    assert _leftovers(tmp_path) == ["profile.csv", "profile.png", "run", "summary.json"]


def test_solve_gas_momentum_adds_ug_column(tmp_path, capsys, fake):
    out = tmp_path / "gas"
    rc, _, _ = _run(capsys, "solve", "microgravity-cell-gas", "--out", str(out))
    assert rc == 0
    header, _ = _read_profile(out / "profile.csv")
    assert header[-1] == "ug_over_dU" and len(header) == 6


def test_solve_toml_file_dry(tmp_path, capsys, fake):
    path = tmp_path / "dry.toml"
    path.write_text('[flow]\nstokes = inf\n[geometry]\nkind = "planar"\n')
    rc, _, _ = _run(capsys, "solve", str(path), "--out", str(tmp_path / "o"))
    assert rc == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["scene"]["flow"]["stokes"] == "inf" and summary["scene"]["name"] == "dry"
    assert summary["scene"]["effects"]["gas_dissipation"] is False


def test_solve_2d_writes_fields(tmp_path, capsys, fake):
    out = tmp_path / "two"
    rc, _, _ = _run(capsys, "solve", "microgravity-cell-1d", "--set", "geometry.dimensions=2",
                    "--out", str(out))
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fields.npz", "fields.png", "profile.csv", "profile.png", "summary.json"]
    with np.load(out / "fields.npz") as f:
        assert f["T_over_dU2"].shape == (12, 5) and f["z_over_d"].shape == (5,)
    assert (out / "fields.png").read_bytes()[:8] == PNG


def test_check_validates_without_solving(tmp_path, capsys, fake):
    out = tmp_path / "chk"
    rc, stdout, _ = _run(capsys, "solve", "planar-couette", "--set", "flow.nu_mean=0.3",
                         "--check", "--out", str(out))
    assert rc == 0 and not fake.calls and not out.exists()
    assert tomllib.loads(stdout)["flow"]["nu_mean"] == 0.3


# ---------------------------------------------------------------- failures


def test_not_converged_writes_failure_json_only(tmp_path, capsys, fake):
    out = tmp_path / "fail"
    _run(capsys, "solve", "microgravity-cell-1d", "--out", str(out))  # an earlier good run
    fake.state["converged"] = False
    rc, _, err = _run(capsys, "solve", "microgravity-cell-1d", "--set", "flow.nu_mean=0.58",
                      "--out", str(out))
    assert rc == 3
    assert [p.name for p in out.iterdir()] == ["failure.json"]  # stale profile files removed
    failure = json.loads((out / "failure.json").read_text())
    assert failure["residual_history"] == [1.0, 0.5, 0.3]
    assert failure["dominant_equation"] == "energy"
    assert failure["summary"]["converged"] is False
    assert failure["summary"]["scene"]["flow"]["nu_mean"] == 0.58
    assert "not converged" in err and "energy" in err and "failure.json" in err
    assert len(err.strip().splitlines()) == 1


def test_nonfinite_profile_is_a_failure(tmp_path, capsys, fake):
    fake.state["nonfinite"] = True
    out = tmp_path / "nan"
    rc, _, _ = _run(capsys, "solve", "microgravity-cell-1d", "--out", str(out))
    assert rc == 3 and [p.name for p in out.iterdir()] == ["failure.json"]


def test_solver_not_implemented_is_a_user_error(tmp_path, capsys, fake):
    fake.state["raise"] = NotImplementedError("2D cells are not available yet")
    rc, _, err = _run(capsys, "solve", "microgravity-cell-1d", "--out", str(tmp_path / "x"))
    assert rc == 2 and "2D cells" in err and _leftovers(tmp_path) == []


BAD_SETS = [
    ("flow.nu_mean=0.6", "flow.nu_mean"), ("flow.nu_mean=0", "flow.nu_mean"),
    ("material.e=1.2", "material.e"), ("bumps.e=0", "bumps.e"),
    ("side_walls.e=-0.1", "side_walls.e"), ("material.mu_f=-0.1", "material.mu_f"),
    ("bumps.mu=-0.1", "bumps.mu"), ("material.beta0=1.5", "material.beta0"),
    ("bumps.beta0=-2", "bumps.beta0"), ("geometry.r_outer=105", "geometry.r_outer"),
    ("geometry.cells=4", "geometry.cells"),
    ("material.ee=0.9", "unknown key 'material.ee' (did you mean 'material.e'?)"),
    ("flow.stokes", "table.key=value"),
]


@pytest.mark.parametrize("override, fragment", BAD_SETS)
def test_bad_scene_exits_2_and_writes_nothing(tmp_path, capsys, fake, override, fragment):
    rc, _, err = _run(capsys, "solve", "microgravity-cell-1d", "--set", override,
                      "--out", str(tmp_path / "out"))
    assert rc == 2 and fragment in err
    assert len(err.strip().splitlines()) == 1
    assert not fake.calls and _leftovers(tmp_path) == []


@pytest.mark.parametrize("text, fragment", [
    ('[flow]\nnu_mean = = 0.3\n', "line 2"),
    ('[materal]\ne = 0.9\n', "did you mean 'material'"),
    ('[geometry]\nr_inner = 120.0\n', "geometry.r_outer"),
])
def test_bad_toml_file_exits_2(tmp_path, capsys, fake, text, fragment):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    rc, _, err = _run(capsys, "solve", str(path), "--out", str(tmp_path / "out"))
    assert rc == 2 and fragment in err and "scene.toml" in err
    assert not fake.calls and _leftovers(tmp_path) == ["scene.toml"]


def test_unknown_scene_and_bad_out(tmp_path, capsys, fake):
    rc, _, err = _run(capsys, "solve", "planar-couete", "--out", str(tmp_path / "o"))
    assert rc == 2 and "did you mean 'planar-couette'" in err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = _run(capsys, "solve", "planar-couette", "--out", str(blocker))
    assert rc == 2 and "--out" in err and not fake.calls
    assert _leftovers(tmp_path) == ["file"]


@pytest.mark.slow
def test_real_solver_end_to_end(tmp_path, capsys):
    """With the real Couette solver (skipped until it imports): exit 0 with the three files,
    or exit 3 with failure.json only; never a traceback."""
    pytest.importorskip("gasgrain.scenes.couette", exc_type=ImportError)
    out = tmp_path / "real"
    rc, _, _ = _run(capsys, "solve", "microgravity-cell-1d", "--set", "geometry.cells=16",
                    "--out", str(out))
    names = sorted(p.name for p in out.iterdir())
    if rc == 0:
        assert names == ["profile.csv", "profile.png", "state.npz", "summary.json"]
        _, data = _read_profile(out / "profile.csv")
        assert data.shape[0] == 16 and np.all(np.isfinite(data))
        summary = json.loads((out / "summary.json").read_text())
        assert summary["converged"] is True and "balances" in summary
        assert summary["scene"]["geometry"]["cells"] == 16
    else:
        assert rc == 3 and names == ["failure.json"]
