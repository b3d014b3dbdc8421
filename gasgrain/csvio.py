"""Small CSV reader with validation, shared by the riser loaders, the ``riser`` CLI and the
measured-profile reader of ``inference``.

A header cell may carry its unit in brackets (``"P_s [Pa]"``); the column is then known by the
bare name (``"P_s"``) and its unit is kept. Every problem is reported as a :class:`ValueError`
whose message names the file and the column (the CLI turns it into a one-line user error).
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path

import numpy as np

from .numbers import read_float

_HEADER = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[([^\]]*)\])?\s*$")


def split_header(cell: str) -> tuple[str, str]:
    """``"P_s [Pa]"`` → ``("P_s", "Pa")``; ``"x"`` → ``("x", "")``."""
    m = _HEADER.match(cell)
    if not m or not m.group(1):
        raise ValueError(f"bad header cell {cell!r}")
    return m.group(1), (m.group(2) or "").strip()


def read_text(path: str | os.PathLike) -> str:
    """The text of a UTF-8 file (a byte-order mark is dropped); every failure is a
    :class:`ValueError` naming the file: missing, a folder, unreadable, not UTF-8."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: cannot read the file (not found)" if not path.exists()
                         else f"{path}: cannot read the file (not a file)")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (undecodable byte at offset {exc.start}); "
                         "save the file as UTF-8 CSV") from None


def read_rows(path: str | os.PathLike) -> list[tuple[int, list[str]]]:
    """Non-empty, non-comment CSV rows of a file as ``(line number, cells)``."""
    text = read_text(path)
    reader = csv.reader(io.StringIO(text, newline=""))
    rows = []
    try:
        for cells in reader:
            if cells and any(c.strip() for c in cells) and not cells[0].lstrip().startswith("#"):
                rows.append((reader.line_num, cells))
    except csv.Error as exc:
        raise ValueError(f"{path}: line {reader.line_num}: malformed CSV ({exc})") from None
    return rows


def header_index(path, cells: list[str], required: tuple[str, ...]) -> tuple[list, list]:
    """Bare names and units of a header row; :class:`ValueError` naming the file on a bad
    cell, a column that appears twice, or a missing required column."""
    try:
        names, units = (list(t) for t in zip(*(split_header(c) for c in cells)))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    seen: dict[str, int] = {}
    for j, name in enumerate(names):
        if name in seen:
            raise ValueError(f"{path}: column {name} appears twice in the header (fields "
                             f"{seen[name] + 1} and {j + 1}); keep one")
        seen[name] = j
    missing = [c for c in required if c not in names]
    if missing:
        raise ValueError(
            f"{path}: missing column(s) {', '.join(missing)} (header has {', '.join(names)})"
        )
    return names, units


def read_columns(
    path: str | os.PathLike,
    required: tuple[str, ...],
    optional: tuple[str, ...] = (),
    *,
    min_rows: int = 1,
) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read a numeric CSV; return ``(columns, units)`` keyed by bare column name.

    Raises
    ------
    ValueError
        When the file is missing, unreadable, not UTF-8 or empty, a column appears twice in
        the header, a required column is absent, a cell is not a finite number, a row has the
        wrong length, or there are fewer than ``min_rows`` rows. The message names the file
        (and the line and column).
    """
    path = Path(path)
    rows = read_rows(path)
    if not rows:
        raise ValueError(f"{path}: empty file (expected a header with {', '.join(required)})")
    names, units = header_index(path, rows[0][1], required)
    wanted = [c for c in (*required, *optional) if c in names]
    idx = {c: names.index(c) for c in wanted}
    data = {c: [] for c in wanted}
    for lineno, row in rows[1:]:
        if len(row) != len(names):
            raise ValueError(f"{path}: line {lineno} has {len(row)} fields, expected {len(names)}")
        for c in wanted:
            text = row[idx[c]].strip()
            try:
                val = read_float(text, allow_inf=False)
            except ValueError as exc:
                raise ValueError(f"{path}: line {lineno}, column {c}: {exc}") from None
            data[c].append(val)
    n = len(rows) - 1
    if n < min_rows:
        raise ValueError(f"{path}: {n} data rows, at least {min_rows} needed")
    return {c: np.asarray(v, dtype=float) for c, v in data.items()}, {c: units[idx[c]] for c in wanted}
