"""The examples in the docstrings of the Couette package run and show what they claim."""

import doctest

import gasgrain.scenes.couette as couette


def test_couette_package_example():
    result = doctest.testmod(couette, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 6
    assert result.failed == 0
