"""Inverse problems on top of :mod:`gasgrain`: fits, sensitivities, experiment design."""

import gasgrain as _gasgrain  # noqa: F401  (enables float64)
