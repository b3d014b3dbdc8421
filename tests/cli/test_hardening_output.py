"""Issue 13, class 1: output locations are checked before any work, staging never leaks.

Every subcommand with ``--out`` gets each bad location (under an existing file, an existing
file where a folder is wanted, a pseudo file system, a read-only folder when not root): exit 2
with one line naming ``--out``, before anything is computed, and nothing left behind. The
stage itself is driven through its failure paths (an error while writing, a non-finite number,
a target that appears as a file before the commit). In-process, about 2 s; one subprocess.
"""

import os

import numpy as np
import pytest

from _harden import assert_nothing_left, assert_one_line, run_main, run_subprocess, snapshot
from gasgrain.cli._common import NonFiniteOutputError, OutputStage, UserError, check_out


def _inputs(tmp):
    """Small valid input files for the subcommands that read one."""
    rng = np.random.default_rng(0)
    pts = tmp / "points.csv"
    xy = rng.uniform(0, 10, size=(400, 2))
    pts.write_text("x,y\n" + "\n".join(f"{a},{b}" for a, b in xy) + "\n")
    samples = tmp / "samples.csv"
    v = rng.normal(size=(50, 2))
    samples.write_text("v_theta,v_z\n" + "\n".join(f"{a},{b}" for a, b in v) + "\n")
    measured = tmp / "measured.csv"
    measured.write_text("r_over_d,sqrtT_over_dU,sigma\n106,0.1,0.01\n108,0.1,0.01\n"
                        "110,0.1,0.01\n")
    return pts, samples, measured


def _commands(tmp):
    pts, samples, measured = _inputs(tmp)
    return {
        "solve": ["solve", "microgravity-cell-1d"],
        "shear": ["shear", "--nu", "0.2", "--stokes", "10"],
        "sensitivity": ["sensitivity", "microgravity-cell-1d", "--param", "rdiss_scale"],
        "fit": ["fit", "microgravity-cell-1d", measured, "--param", "rdiss_scale"],
        "figure fig2": ["figure", "fig2"],
        "figure fig3": ["figure", "fig3"],
        "riser eos": ["riser", "eos"],
        "riser rdf": ["riser", "rdf", pts, "--width", "10", "--height", "10"],
        "riser temperature": ["riser", "temperature", samples],
    }


def _bad_folders(tmp):
    afile = tmp / "afile.txt"
    afile.write_text("x\n")
    bad = {
        "under a file": afile / "out",
        "an existing file": afile,
        "a pseudo file system": "/sys/gasgrain-test/out",
    }
    if os.geteuid() != 0:  # root writes into read-only folders
        ro = tmp / "readonly"
        ro.mkdir()
        ro.chmod(0o555)
        bad["a read-only folder"] = ro / "out"
    return bad


def test_bad_out_rejected_before_any_work(tmp_path):
    commands = _commands(tmp_path)
    bad = _bad_folders(tmp_path)
    before = snapshot(tmp_path)
    for cmd, argv in commands.items():
        for what, out in bad.items():
            rc, _, err = run_main(argv + ["--out", out], cwd=tmp_path)
            line = assert_one_line(rc, err, 2, "--out")
            assert "Traceback" not in line, (cmd, what)
            assert_nothing_left(tmp_path, before)
    # synth writes a folder like the others: an existing file, or a folder under a file, is
    # refused
    synth = ["synth", "microgravity-cell-1d", "--noise", "0.02"]
    for out in (tmp_path / "afile.txt", tmp_path / "afile.txt" / "x", "/sys/gasgrain-test/x"):
        rc, _, err = run_main(synth + ["--out", out], cwd=tmp_path)
        assert_one_line(rc, err, 2, "--out")
    assert_nothing_left(tmp_path, before)


def test_check_out_accepts_what_can_be_made(tmp_path):
    assert check_out(tmp_path / "a" / "b" / "c") == tmp_path / "a" / "b" / "c"
    (tmp_path / "f.csv").write_text("old\n")
    check_out(tmp_path / "f.csv", file=True)  # an existing file may be replaced
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv"]  # the probe is gone


def test_stage_cleans_up_on_every_failure_path(tmp_path):
    before = snapshot(tmp_path)
    out = tmp_path / "new" / "deeper"
    # an error while writing
    with pytest.raises(RuntimeError):
        with OutputStage(out) as st:
            st.write_text("a.txt", "x")
            raise RuntimeError("boom")
    assert_nothing_left(tmp_path, before)
    # a non-finite number in a CSV column that must hold one
    with pytest.raises(NonFiniteOutputError, match="column g"):
        with OutputStage(out) as st:
            st.write_text("ok.json", "{}")
            st.write_text("rdf.csv", "r,g\n0.5,1.0\n1.5,nan\n")
    assert_nothing_left(tmp_path, before)
    # ... and in JSON
    with pytest.raises(NonFiniteOutputError, match="theta"):
        with OutputStage(out) as st:
            st.write_json("temperature.json", {"theta": float("inf")})
    assert_nothing_left(tmp_path, before)
    # the target becomes a file between the check and the commit
    (tmp_path / "new").write_text("in the way\n")
    before = snapshot(tmp_path)
    with pytest.raises(UserError, match="--out"):
        with OutputStage(out) as st:
            st.write_text("a.txt", "x")
    assert_nothing_left(tmp_path, before)


def test_stage_policy_for_allowed_gaps(tmp_path):
    with OutputStage(tmp_path / "o") as st:
        st.write_text("rdf.csv", "r,g,W_over_theta,F\n0.5,0,inf,nan\n1.5,1,0,0\n")
        st.write_text("fig2.csv", "stokes,r_over_d,ug_over_dU\ninf,1,nan\n")
        st.write_text("sensitivity.csv", "point,r_over_d,sqrtT_over_dU\nnan,1,0.2\n")
        st.write_json("failure.json", {"residual_history": [1.0, float("nan")],
                                        "scene": {"flow": {"stokes": float("inf")}}})
    assert (tmp_path / "o" / "rdf.csv").read_text().splitlines()[1] == "0.5,0,,"
    assert (tmp_path / "o" / "fig2.csv").read_text().splitlines()[1] == "inf,1,"
    assert (tmp_path / "o" / "sensitivity.csv").read_text().splitlines()[1] == ",1,0.2"
    text = (tmp_path / "o" / "failure.json").read_text()
    assert "null" in text and '"inf"' in text and "NaN" not in text


def test_subprocess_bad_out(tmp_path):
    (tmp_path / "afile").write_text("x\n")
    before = snapshot(tmp_path)
    rc, _, err = run_subprocess(["riser", "eos", "--out", tmp_path / "afile" / "o"],
                                cwd=tmp_path, timeout=120)
    assert_one_line(rc, err, 2, "--out")
    assert_nothing_left(tmp_path, before)
