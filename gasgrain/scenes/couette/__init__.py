"""The microgravity Couette cell of P1, 1D (radial profile) and 2D (r, z with side walls).

One package, one way through it: :mod:`.model` (parameters and static structure) ->
:mod:`.terms` (shared closures-based terms, walls and operators) -> :mod:`.residual1d` /
:mod:`.residual2d` (one assembly per dimension) -> :mod:`.solve` (the driver: solves,
robust solves, implicit derivatives, sweeps, scenes) and :mod:`.audit` (torque and power
audits). :mod:`.parameters` holds the one parameter table and maps a scene to
``(model, params)``; it imports no JAX, and neither does importing this package: the names
below are loaded on first use (PEP 562), so the command line reads the table quickly.

>>> import gasgrain; gasgrain.enable_float64()
>>> from gasgrain.scenes.spec import load_scene
>>> from gasgrain.scenes.couette import solve_scene
>>> result = solve_scene(load_scene("microgravity-cell-dilute", ["geometry.cells=16"]))
>>> bool(result.converged), result.validity.violated
(True, [])
>>> b = result.summary["balances"]   # torque and power balances close at the root
>>> bool(b["torque_imbalance_rel"] < 1e-6)
True
"""

from __future__ import annotations

import importlib


_EXPORTS = {
    "balances": "audit",
    "CouetteModel": "model", "CouetteParams": "model",
    "PARAMETERS": "parameters", "cell_from_scene": "parameters",
    "model_from_scene": "parameters", "params_from_scene": "parameters",
    **{name: "solve" for name in (
        "PTC_DT0", "PTC_DT0_WARM", "CouetteResult", "continuation", "initial_guess",
        "make_residual", "observables", "plot_fields", "profile", "residual_parts",
        "solve_couette", "solve_couette_with_guess", "solve_robust", "solve_scene",
        "steady_state", "steady_state_with_info", "root_state")},
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
