"""gasgrain.scenes.diagnosis: the failure mode comes from the solver's outcome, the physical
reading only from a finite, physical iterate (issue 13 class 5). Pure numpy, < 0.1 s."""

import json

import numpy as np

from gasgrain.scenes.diagnosis import diagnose, history_trend

NAN = float("nan")


def _pad(h, n=61):
    return list(h) + [NAN] * (n - len(h))


def _text(d):
    return " ".join([d.message, *d.suggestions, *d.notes])


def test_overflow_is_not_called_a_jam():
    # the dilute cell at St = 1: the iterate overflowed; nu read from it is 1.000
    d = diagnose("nonfinite", steps=4, max_steps=60,
                 residual_history=_pad([3.0, 1.0, 0.8, 5.0, float("inf")]),
                 nu=np.full(16, 1.0), T=np.full(16, 1e-3), r=np.arange(16.0), packing=0.64)
    assert d.mode == "nonfinite" and not d.jammed
    assert "jam" not in _text(d) and "max_steps" not in _text(d)
    assert d.first_nonfinite_step == 4 and d.residual_history == [3.0, 1.0, 0.8, 5.0]
    assert "overflowed at step 4" in d.message


def test_line_search_early_does_not_ask_for_more_steps():
    d = diagnose("line_search_failed", steps=3, max_steps=60,
                 residual_history=_pad([2.0, 1.5, 1.4, 1.39]),
                 nu=np.full(8, 0.3), T=np.full(8, 0.01), packing=0.64)
    assert d.mode == "line_search" and "after 3 of 60" in d.message
    assert not any("max_steps" in s for s in d.suggestions)
    # the record alone names no concrete change (advice comes from search_advice's trials)
    assert d.suggestions == []


def test_step_budget_while_converging_asks_for_more_steps():
    h = [10.0 * 0.3**k for k in range(61)]
    d = diagnose("max_steps_reached", steps=60, max_steps=60, residual_history=h,
                 nu=np.full(8, 0.3), T=np.full(8, 0.01), tol=1e-40)
    assert d.mode == "step_budget" and d.trend == "converging"
    assert d.suggestions[0].startswith("--set numerics.max_steps=")
    # rate 0.3 from 10 * 0.3**60 = 4.2e-31 down to 1e-40: ln(4.2e9) / ln(1 / 0.3) = 18.5,
    # so 19 more steps; twice that and 10 over the 60 taken
    n = int(d.suggestions[0].partition(":")[0].split("=")[1])
    assert n % 10 == 0 and n >= 60 + 2 * 19 + 10


def test_stalled_near_packing_is_a_jam_with_location():
    nu = np.linspace(0.3, 0.6395, 10)
    T = np.linspace(1e-2, 1e-10, 10)
    h = [1.0, 0.5, 0.3] + [0.2001 - 1e-5 * k for k in range(58)]
    d = diagnose("max_steps_reached", steps=60, max_steps=60, residual_history=h, nu=nu, T=T,
                 r=np.linspace(105.5, 113.5, 10), packing=0.64)
    assert d.trend == "stalled" and d.jammed and d.jam_location == 113.5
    assert "jams near r/d = 113.5" in d.notes[0]
    assert not any("max_steps" in s for s in d.suggestions)


def test_iterate_outside_the_domain_is_bounds_not_jam():
    d = diagnose("line_search_failed", steps=10, max_steps=60,
                 residual_history=_pad([1.0] * 11), nu=np.array([0.2, 0.7]),
                 T=np.array([0.1, 0.1]), packing=0.64)
    assert d.mode == "bounds" and not d.jammed
    assert "left the physical domain" in d.notes[0]


def test_converged_and_json_finite():
    d = diagnose("successful", steps=7, max_steps=60, residual_history=_pad([1, 1e-3, 1e-11]))
    assert d.mode == "converged" and d.suggestions == []
    for case in (d, diagnose("nonfinite", steps=0, max_steps=60, residual_history=[NAN])):
        json.dumps(case.to_dict(), allow_nan=False)


def test_trend():
    assert history_trend([1, 0.1, 0.01, 1e-3, 1e-4]) == "converging"
    assert history_trend([1, 0.99, 0.985, 0.98, 0.975]) == "stalled"
    assert history_trend([1, 2, 4]) == "diverging"
    assert history_trend([1]) == "unknown"


def test_finite_but_blown_up_iterate_is_not_judged():
    # the dilute cell at St = 1 before the fix: the accepted iterates stayed finite while the
    # residual went 0.30 -> 2.6e19 -> 3.5e111, and nu read from the last one was 1.000
    h = _pad([1.31, 0.49, 0.30, 2.6e19, 3.5e111])
    d = diagnose("line_search_failed", steps=4, max_steps=60, residual_history=h,
                 nu=np.full(8, 0.6395), T=np.full(8, 1e-12), packing=0.64)
    assert d.mode == "nonfinite" and d.blowup_step == 3 and not d.jammed
    assert "blew up at step 3" in d.message and "jam" not in _text(d)
    assert not any("max_steps" in s for s in d.suggestions)
