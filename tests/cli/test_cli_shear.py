"""``gasgrain shear``: contract columns, dry limit, Sangani-type fall, user errors (exit 2)."""

import csv
import math

import pytest

from gasgrain.cli.main import main


COLUMNS = ["nu", "e", "friction", "rdiss_scale", "stokes", "T_over_dgamma2",
           "viscous_over_collisional"]


def _j(nu):  # Jenkins–Richman J with CS g0 (docs/physics.md §2, §3.1)
    g = nu * (1 - nu / 2) / (1 - nu) ** 3
    return 1 + math.pi / 12 * (1 + 5 / (8 * g)) ** 2


def _rows(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(ln for ln in fh if not ln.startswith("#"))
        assert reader.fieldnames == COLUMNS
        return list(reader)


def test_sweep_writes_contract_files(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["shear", "--nu", "0.1", "0.4", "--e", "0.95", "--stokes", "3", "10", "100",
               "1000", "inf", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "St*" in text and "T/(d g)^2" in text
    rows = _rows(out / "shear.csv")
    assert len(rows) == 10
    png = (out / "shear.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out.iterdir()) == ["shear.csv", "shear.json", "shear.png"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".gasgrain-tmp")]
    for nu in (0.1, 0.4):
        mine = [r for r in rows if float(r["nu"]) == nu]
        assert [r["stokes"] for r in mine] == ["3", "10", "100", "1000", "inf"]
        t = [float(r["T_over_dgamma2"]) for r in mine]
        assert t[-1] == pytest.approx(_j(nu) / (15 * 0.05), rel=1e-9)  # dry limit
        assert all(a < b for a, b in zip(t, t[1:]))  # falls as St decreases
        ratio = [float(r["viscous_over_collisional"]) for r in mine]
        assert ratio[-1] == 0 and all(a > b for a, b in zip(ratio, ratio[1:]))
    dry04 = [r for r in rows if float(r["nu"]) == 0.4 and r["stokes"] == "inf"][0]
    assert float(dry04["T_over_dgamma2"]) == pytest.approx(2.0390, abs=6e-5)  # docs/physics.md §5.1


def test_friction_and_sensitivities(tmp_path):
    out = tmp_path / "o"
    rc = main(["shear", "--nu", "0.4", "--friction", "0.1", "--rdiss-scale", "2",
               "--stokes", "inf", "20", "--sensitivities", "--out", str(out)])
    assert rc == 0
    rows = _rows(out / "shear.csv")
    assert rows[0]["friction"] == "0.1" and rows[0]["rdiss_scale"] == "2"
    assert float(rows[0]["T_over_dgamma2"]) == pytest.approx(0.4923, abs=6e-5)
    with open(out / "shear_sensitivities.csv", newline="") as fh:
        sens = list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))
    assert len(sens) == 2
    assert float(sens[0]["dlnT_dstokes"]) == 0.0  # dry
    assert float(sens[1]["dlnT_dstokes"]) > 0 and float(sens[1]["dlnT_drdiss_scale"]) < 0


def test_default_run(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["shear", "--out", str(out)]) == 0
    rows = _rows(out / "shear.csv")
    assert len(rows) == 6 * 18
    assert sum(r["stokes"] == "inf" for r in rows) == 6


@pytest.mark.parametrize("argv,field", [
    (["--nu", "0.7"], "nu"),
    (["--nu", "0.2", "0"], "nu"),
    (["--nu", "-0.1"], "nu"),
    (["--e", "0"], "e="),
    (["--e", "1.5"], "e="),
    (["--friction", "-0.1"], "friction"),
    (["--friction", "0.7"], "friction"),  # e_eff = 0.95 - 0.35π < 0
    (["--stokes", "10", "-1"], "stokes"),
    (["--stokes", "0"], "stokes"),
    (["--stokes", "nan"], "stokes"),
    (["--rdiss-scale", "0"], "rdiss-scale"),
    (["--eps-m", "1.5"], "eps-m"),
    (["--nu", "abc"], "abc"),
    (["--bogus", "1"], "--bogus"),
    (["--g0", "nope"], "--g0"),
])
def test_user_errors_exit_2_without_files(tmp_path, capsys, argv, field):
    out = tmp_path / "o"
    rc = main(["shear", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert field in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["shear", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for opt in ("--nu", "--e", "--friction", "--rdiss-scale", "--stokes", "--out", "--eps-m"):
        assert opt in text


def test_choices_match_closure_catalogue():
    from gasgrain.cli import shear as cli
    from gasgrain.closures import kinetic_theory as kt

    assert cli._RADIAL == kt.RADIALS and cli._TRANSPORT == kt.TRANSPORTS
    assert cli._DISSIPATION == tuple(kt.DISSIPATIONS) and cli._FRICTION == tuple(kt.FRICTIONS)


def test_repeated_and_listed_flags_both_make_a_sweep(tmp_path):
    from gasgrain.cli.main import main

    out = tmp_path / "o"
    rc = main(["shear", "--nu", "0.4", "--nu", "0.1", "--stokes", "1", "10",
               "--stokes", "inf", "--out", str(out)])
    assert rc == 0
    rows = [ln for ln in (out / "shear.csv").read_text().strip().splitlines()
            if not ln.startswith("#")][1:]
    assert len(rows) == 2 * 3
    assert {r.split(",")[0] for r in rows} == {"0.4", "0.1"}


def test_dry_only_sweep_still_plots(tmp_path):
    from gasgrain.cli.main import main

    out = tmp_path / "o"
    assert main(["shear", "--stokes", "inf", "--out", str(out)]) == 0
    assert (out / "shear.png").stat().st_size > 0
