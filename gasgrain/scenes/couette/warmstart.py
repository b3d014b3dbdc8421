"""A converged state on disk, to start a later solve from (``gasgrain solve --start-from``).

``state.npz`` holds the solver's unknowns of a converged solution: ``Y`` (one row per radial
cell with its two wall ghosts; per row the fields of :attr:`.model.CouetteModel.fields`, in
2D for every z cell with its two ghosts), ``z`` (the global unknown ``ln p``), the radial
cell faces ``r_faces`` (in d), in 2D the depth faces ``z_faces`` (in d), the names of the
fields (``fields``), and ``meta``: a JSON text with the scene name, its St and nu_mean, the
number of cells and the dimensions. The state is dimensionless, in the units of the
unknowns (speeds in ΔU, ``log_T`` of T/ΔU², ``x_nu`` the solid-fraction variable).

:func:`state_mismatch` compares a saved state with a model without compiling anything: a
state of another grid (cells, cells_z, dimensions, radii, stretch, depth) or of other
unknowns (``effects.gas_momentum`` adds ``u_g``) cannot start the solve, and the message
names the scene key that differs. Parameters (St, nu_mean, restitution coefficients, wall
speeds, ...) may differ: that is what a warm start from a neighbour is for.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["SavedState", "STATE_FILE", "state_arrays", "load_state", "state_mismatch",
           "initial_state"]

STATE_FILE = "state.npz"


@dataclasses.dataclass(frozen=True)
class SavedState:
    """A state read by :func:`load_state` (or made by :func:`state_arrays`)."""

    Y: np.ndarray
    z: np.ndarray
    r_faces: np.ndarray
    z_faces: np.ndarray | None
    fields: tuple[str, ...]
    meta: dict


def state_arrays(model, scene, Y, z) -> dict:
    """The arrays of ``state.npz`` for the converged ``Y, z`` of ``model`` (built from
    ``scene``), for :func:`numpy.savez`."""
    St = float(scene.flow.stokes)
    meta = dict(scene=getattr(scene, "name", "scene"), dimensions=2 if model.nz else 1,
                cells=int(model.grid.n), cells_z=int(model.nz), kind=model.grid.kind,
                stokes=St if math.isfinite(St) else "inf", nu_mean=float(scene.flow.nu_mean))
    out = dict(Y=np.asarray(Y, dtype=float), z=np.asarray(z, dtype=float),
               r_faces=np.asarray(model.grid.faces, dtype=float),
               fields=np.asarray(model.fields, dtype=str), meta=np.asarray(json.dumps(meta)))
    if model.nz:
        out["z_faces"] = np.asarray(model.z_faces, dtype=float)
    return out


def load_state(path) -> SavedState:
    """Read ``state.npz`` (``path`` the file or its folder); :class:`ValueError` with a
    one-line reason if it is missing or not a state file."""
    path = Path(path)
    if path.is_dir():
        path = path / STATE_FILE
    if not path.is_file():
        raise ValueError(f"{path.parent} holds no {STATE_FILE} (gasgrain solve writes one "
                         "beside every solution it writes)")
    try:
        with np.load(path, allow_pickle=False) as f:
            d = {k: f[k] for k in f.files}
        meta = json.loads(str(d["meta"]))
        return SavedState(Y=np.asarray(d["Y"], dtype=float), z=np.asarray(d["z"], dtype=float),
                          r_faces=np.asarray(d["r_faces"], dtype=float),
                          z_faces=(np.asarray(d["z_faces"], dtype=float) if "z_faces" in d
                                   else None),
                          fields=tuple(str(x) for x in d["fields"]), meta=meta)
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ValueError(f"{path} is not a state file of gasgrain solve ({exc})") from None


def state_mismatch(model, state: SavedState) -> str | None:
    """Why ``state`` cannot start a solve of ``model`` (naming the scene key), or None."""
    dims, sdims = (2 if model.nz else 1), int(state.meta.get("dimensions", 1))
    if dims != sdims:
        return f"its state is {sdims}D, this scene {dims}D (geometry.dimensions)"
    if state.meta.get("kind", model.grid.kind) != model.grid.kind:
        return (f"its state is of the {state.meta.get('kind')} cell, this scene the "
                f"{model.grid.kind} one (geometry.kind)")
    faces = np.asarray(model.grid.faces, dtype=float)
    if state.r_faces.shape != faces.shape:
        return (f"its state has {state.r_faces.size - 1} radial cells, this scene "
                f"{faces.size - 1} (geometry.cells)")
    if not np.allclose(state.r_faces, faces, rtol=1e-12, atol=1e-12):
        return ("its radial grid differs from this scene's at the same number of cells "
                "(geometry.r_inner, geometry.r_outer, geometry.gap or geometry.stretch)")
    if model.nz:
        zf = np.asarray(model.z_faces, dtype=float)
        if state.z_faces is None or state.z_faces.shape != zf.shape:
            n = None if state.z_faces is None else state.z_faces.size - 1
            return f"its state has {n} depth cells, this scene {zf.size - 1} (geometry.cells_z)"
        if not np.allclose(state.z_faces, zf, rtol=1e-12, atol=1e-12):
            return "its depth grid differs from this scene's (geometry.depth)"
    if tuple(state.fields) != tuple(model.fields):
        return (f"its unknowns are {', '.join(state.fields)}, this scene's "
                f"{', '.join(model.fields)} (effects.gas_momentum)")
    shape = (model.nr + 2, model.block_size)
    if state.Y.shape != shape:
        return f"its state has shape {state.Y.shape}, this scene's solver needs {shape}"
    if not (np.all(np.isfinite(state.Y)) and np.all(np.isfinite(state.z))):
        return "its state holds non-finite values"
    return None


def initial_state(model, initial):
    """``(Y0, z0)`` as JAX arrays of the model's dtype from a :class:`SavedState`, a
    ``(Y, z)`` pair or an object with ``Y`` and ``z`` (a converged ``CouetteResult``);
    :class:`ValueError` naming the mismatch when they do not fit the model."""
    import jax.numpy as jnp

    if isinstance(initial, SavedState):
        why = state_mismatch(model, initial)
        if why:
            raise ValueError(f"initial state: {why}")
        Y, z = initial.Y, initial.z
    elif isinstance(initial, (tuple, list)):
        Y, z = initial
    else:
        Y, z = initial.Y, initial.z
    if Y is None or z is None:
        raise ValueError("initial state: no state (a solve that did not converge has none)")
    shape = (model.nr + 2, model.block_size)
    if tuple(np.shape(Y)) != shape:
        raise ValueError(f"initial state: shape {tuple(np.shape(Y))}, this scene's solver "
                         f"needs {shape} (geometry.cells, geometry.cells_z, "
                         "effects.gas_momentum)")
    return jnp.asarray(Y, model.dtype), jnp.asarray(z, model.dtype)
