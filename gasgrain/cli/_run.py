"""What one command-line run records about itself, and the warnings it prints.

Provenance. :func:`begin` (called by ``main``) records the command line and the time; a
subcommand that loads a scene calls :func:`record_scene` with the resolved scene (every
``--set`` applied). :func:`provenance` is the block that every JSON file a run writes starts
with (``OutputStage.write_json`` adds it): ``gasgrain_version``, ``jax_version``,
``command_line``, ``date`` (UTC, ISO 8601) and ``resolved_scene`` (``null`` for a command
without a scene, e.g. ``riser``). A run over several scenes (a sweep of cases) records each
one with :func:`record_scene`; ``resolved_scene`` is then the list of them.

Warnings. :class:`WarningLog` collects ``gasgrain: warning:`` lines during a run and prints
each distinct line once on stderr, with ``(N times)`` when it occurred more than once, so a
study of six cases that all violate one criterion prints one line, not six. Notes about the
geometry (a property of the cell, true of every solution) go through :meth:`WarningLog.note`
and print once as ``gasgrain: note:``.
"""

from __future__ import annotations

import datetime as _dt
import sys
from typing import Any

__all__ = ["begin", "record_scene", "provenance", "WarningLog", "PROVENANCE_KEYS"]

#: The keys :func:`provenance` adds to every JSON file, in this order.
PROVENANCE_KEYS = ("gasgrain_version", "jax_version", "command_line", "date", "resolved_scene")

_state: dict[str, Any] = {"argv": None, "date": None, "scenes": []}


def begin(argv: list[str] | None) -> None:
    """Start a run: remember its command line (``gasgrain`` and its arguments) and time."""
    args = list(sys.argv[1:] if argv is None else argv)
    _state["argv"] = ["gasgrain", *map(str, args)]
    _state["date"] = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    _state["scenes"] = []


def record_scene(scene) -> None:
    """Record a resolved scene (a :class:`gasgrain.scenes.spec.Scene`) this run uses."""
    from ..scenes.spec import scene_to_dict

    doc = scene_to_dict(scene)
    if doc not in _state["scenes"]:
        _state["scenes"].append(doc)


def _versions() -> tuple[str, str]:
    from importlib import metadata

    try:
        gg = metadata.version("gasgrain")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        from .. import __version__ as gg
    try:
        jx = metadata.version("jax")
    except metadata.PackageNotFoundError:
        jx = None
    return gg, jx


def provenance() -> dict[str, Any]:
    """The provenance block of this run (module docstring)."""
    gg, jx = _versions()
    scenes = _state["scenes"]
    if _state["date"] is None:
        begin(None)
    return {
        "gasgrain_version": gg,
        "jax_version": jx,
        "command_line": list(_state["argv"]),
        "date": _state["date"],
        "resolved_scene": None if not scenes else scenes[0] if len(scenes) == 1 else scenes,
    }


class WarningLog:
    """Collect warning lines; :meth:`flush` prints each distinct one once (with a count).

    ``log = WarningLog(); log.warn("..."); ...; log.flush()``. :attr:`lines` gives the
    distinct messages in first-seen order (for ``summary.json``).
    """

    def __init__(self, stream=None):
        self._counts: dict[str, int] = {}
        self._notes: dict[str, int] = {}
        self._stream = stream

    def warn(self, message: str) -> None:
        self._counts[message] = self._counts.get(message, 0) + 1

    def extend(self, messages) -> None:
        for m in messages or []:
            self.warn(m)

    def note(self, message: str) -> None:
        self._notes[message] = self._notes.get(message, 0) + 1

    @property
    def lines(self) -> list[str]:
        return list(self._counts)

    @property
    def notes(self) -> list[str]:
        return list(self._notes)

    def counts(self) -> dict[str, int]:
        return dict(self._counts)

    def flush(self) -> None:
        """Print the notes, then the warnings, each distinct line once; empty the log."""
        stream = self._stream or sys.stderr
        for m in self._notes:
            print(f"gasgrain: note: {m}", file=stream)
        for m, n in self._counts.items():
            suffix = f" ({n} times)" if n > 1 else ""
            print(f"gasgrain: warning: {m}{suffix}", file=stream)
        self._counts.clear()
        self._notes.clear()
