"""The one strict reader of numbers written as text (:mod:`gasgrain.numbers`), and its users
below the command line: CSV cells (:mod:`gasgrain.csvio`) and sweep bounds."""

import math

import pytest

from gasgrain.csvio import read_columns
from gasgrain.numbers import read_float
from inference.sensitivity import parse_sweep


@pytest.mark.parametrize("text, value", [
    ("0.5", 0.5), ("-3", -3.0), ("1e-4", 1e-4), (".5", 0.5), ("5.", 5.0), (" 2 ", 2.0),
    ("1.7976931348623157e308", 1.7976931348623157e308), ("inf", math.inf),
    ("-Infinity", -math.inf), ("+INF", math.inf),
])
def test_accepted(text, value):
    assert read_float(text) == value


@pytest.mark.parametrize("text", ["", "nan", "-NaN", "1e400", "-1e999", "0x10", "1_000",
                                  "1,5", "one", "1e", "--1"])
def test_rejected(text):
    with pytest.raises(ValueError) as info:
        read_float(text)
    assert "\n" not in str(info.value)


def test_overflow_is_not_infinity():
    with pytest.raises(ValueError, match="overflows"):
        read_float("1e400")


def test_infinity_where_finite_is_required():
    with pytest.raises(ValueError, match="finite"):
        read_float("inf", allow_inf=False)


def test_csv_cells_are_read_strictly(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("r_over_d,sqrtT_over_dU,sigma\n1,0.1,0.01\n2,1_0,0.01\n")
    with pytest.raises(ValueError, match=r"line 3, column sqrtT_over_dU: not a number"):
        read_columns(path, ("r_over_d", "sqrtT_over_dU", "sigma"))


@pytest.mark.parametrize("bad", ["flow.stokes=1_0:100:3", "flow.stokes=1e400:10:3",
                                 "flow.stokes=inf:10:3", "flow.stokes=nan:10:3"])
def test_sweep_bounds_are_read_strictly(bad):
    with pytest.raises(ValueError, match="START and STOP must be finite numbers"):
        parse_sweep(bad)
