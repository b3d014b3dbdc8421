"""The command line's one validity story: how every subcommand that solves reports the
validity block (:mod:`gasgrain.scenes.validity`) of the states it uses.

- A state at the packing limit is refused like ``gasgrain solve`` refuses it: exit 3, only
  ``failure.json`` (the diagnosis, the validity block, what to try; :func:`packing_failure`),
  unless ``--allow-packing`` (:func:`refuse`). Studies over many states (a sensitivity
  sweep, ``figure fig2``) flag each state instead.
- Every other violated criterion is one ``gasgrain: warning:`` line, and each geometry note
  (a property of the cell, true of every solution) one ``gasgrain: note:`` line, each
  distinct line printed once per run (:func:`log_block` into a
  :class:`gasgrain.cli._run.WarningLog`).
- JSON files carry the block under ``validity`` and the notes under ``geometry_notes``
  (:func:`validity_doc`).
"""

from __future__ import annotations

from pathlib import Path

from ..scenes.validity import at_packing_limit as packs
from ..scenes.validity import violations as criterion_lines
from ._common import OutputStage, OutsideTheoryError, remove_stale

__all__ = ["packs", "geometry_notes", "criterion_lines", "log_block", "validity_doc",
           "packing_failure", "refuse"]


def geometry_notes(block) -> list[str]:
    """The geometry notes of a validity block (``block["geometry_notes"]``)."""
    return list((block or {}).get("geometry_notes") or [])


def log_block(log, block, allow_packing: bool) -> None:
    """One note per geometry note and one warning per violated criterion into ``log``; the
    packing line only where the state is written anyway (``allow_packing``), since a refusal
    says it in its own message."""
    for m in geometry_notes(block):
        log.note(m)
    for name, line in criterion_lines(block).items():
        if name != "packing" or allow_packing:
            log.warn(line)


def validity_doc(block) -> dict:
    """``validity`` (the block) and ``geometry_notes`` for a JSON file."""
    return dict(validity=block, geometry_notes=geometry_notes(block))


def packing_failure(scene, block, summary, *, what: str | None = None,
                    advice=()) -> tuple[dict, str]:
    """``failure.json`` and the one-line message of a state at the packing limit.

    ``what`` names the state when it is not the solution itself (e.g. "the fitted state");
    ``advice`` are suggestions already tried (:mod:`gasgrain.scenes.couette.advice`), else
    the one suggestion that always applies, ``--allow-packing``."""
    e = block["criteria"]["packing"]
    w = e.get("where") or {}
    where = ""
    if "r_over_d" in w:
        where = f" at r/d {w['r_over_d'][0]:.4g}-{w['r_over_d'][1]:.4g}"
    if "z_over_d" in w:
        where += f", z/d {w['z_over_d'][0]:.4g}-{w['z_over_d'][1]:.4g}"
    diagnosis = (f"nu reaches {e['worst']:.3f}, at or beyond the packing limit "
                 f"{e['bound']:g} of g0 = {block.get('g0')}, in "
                 f"{100 * e['fraction']:.3g} % of the cell{where}: the layer is jammed and "
                 "kinetic theory has no collisional steady state there; the converged numbers "
                 "are not a prediction")
    suggestions = [a.text for a in advice] or [
        "--allow-packing: writes the results anyway, with the violation recorded"]
    failure = dict(result="packing_limit", diagnosis=diagnosis, validity=block,
                   suggestions=suggestions, advice=[a.to_dict() for a in advice],
                   summary={**summary, "converged": False, "numerically_converged": True})
    tip = "" if suggestions[0].startswith("--allow-packing") else \
        ", or --allow-packing to write the results anyway"
    state = f"{what}: " if what else ""
    message = (f"{scene.name}: {state}Newton converged, but {diagnosis}; try: "
               f"{suggestions[0]}{tip}")
    return failure, message


def refuse(scene, block, what: str, doc: dict, out: Path, outputs) -> None:
    """Write ``failure.json`` of the packed state ``what`` into ``out`` (removing this
    command's other ``outputs`` there) and raise :class:`OutsideTheoryError` (exit 3)."""
    failure, message = packing_failure(scene, block, doc, what=what)
    with OutputStage(out) as st:
        st.write_json("failure.json", failure)
    remove_stale(out, outputs, st.names)
    raise OutsideTheoryError(message + f"; wrote {out / 'failure.json'}",
                             files={"failure.json": out / "failure.json"})
