"""Shared pieces of the command-line interface: user errors, output folders, atomic writes.

Every subcommand module exposes ``add_parser(subparsers)`` (which registers its parser and sets
``func`` to its runner). A runner raises :class:`UserError` for anything the user can fix
(exit 2) and :class:`NotConvergedError` when a solve fails (exit 3); ``main`` turns both into
one line on stderr, never a traceback. :func:`run_command` is what ``main`` calls: it checks
the output location first (:func:`check_out`), then runs the subcommand.

Output location. :func:`check_out` is the one check of ``--out`` for every subcommand, run
before any work starts: the folder must be creatable and
writable, which is tested by creating and removing a probe folder in the nearest existing
ancestor; anything else exits 2 with one line naming ``--out``.

Outputs are staged: a runner writes every file through an :class:`OutputStage`, which writes
into a hidden temporary folder (``.gasgrain-tmp-*``) in the nearest existing ancestor of
``--out`` and moves each file into place only when the runner finished without error, so a
failed run leaves no partial or corrupt files, no staging folder and no new empty folders.

Numbers in files. Before anything is moved into place, every staged ``.json``, ``.csv`` and
``.npz`` file is checked for non-finite numbers (:func:`validate_staged`); a NaN or infinity
where a value is expected fails the run with exit 3 and one line naming the file and the
field (:class:`NonFiniteOutputError`). The only exceptions, documented in the README:

- ``+inf`` in a field named ``stokes`` (:data:`INF_FIELDS`): the literal ``inf`` of the dry
  cell, written as ``inf`` in CSV and as the string ``"inf"`` in JSON;
- the CSV columns of :data:`EMPTY_FIELDS`, where a row may have no value (an empty bin, the
  dry cell's gas columns, a sweep point that did not converge): written as an empty field;
- diagnostic reports (:data:`DIAGNOSTIC_FILES`, ``failure.json``), which describe a failed
  iterate: a non-finite number there is written as ``null``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any


class UserError(Exception):
    """An error the user can fix (bad value, malformed file): exit code 2."""

    exit_code = 2


class NotConvergedError(Exception):
    """A solve that did not converge: exit code 3. ``files`` are written even so."""

    exit_code = 3
    label = "not converged"

    def __init__(self, message: str, files: dict[str, Any] | None = None):
        super().__init__(message)
        self.files = files or {}


class OutsideTheoryError(NotConvergedError):
    """A solve that converged to a state outside the theory (solid fraction at the packing
    limit): exit code 3, like a failed solve, with ``failure.json``."""

    label = "outside the theory"


class NonFiniteOutputError(Exception):
    """A result holds NaN or infinity where a file needs a number: exit 3, nothing written."""

    exit_code = 3


#: Fields (CSV columns, JSON keys) where ``+inf`` is a value: the dry cell's Stokes number.
INF_FIELDS = frozenset({"stokes"})

#: CSV file -> columns whose value may be absent in a row, written as an empty field
#: (``"*"``: any column). Documented in the README ("Errors, exit codes and output files").
EMPTY_FIELDS: dict[str, frozenset[str] | str] = {
    # dry cell: no gas velocity
    "fig2.csv": frozenset({"ug_over_dU", "ug_minus_us_max_over_dU"}),
    # an empty bin (g = 0): no potential of mean force, no mean force
    "rdf.csv": frozenset({"W_over_theta", "F"}),
    # no --sweep: the point has no sweep value; a sweep point that did not converge: no values
    "sensitivity.csv": "*",
    # elastic (e_eff = 1) and dry: no steady state, T grows without bound; Gamma_c = 0
    "shear.csv": frozenset({"T_over_dgamma2", "viscous_over_collisional"}),
    "shear_sensitivities.csv": "*",
}

#: Reports of a failed solve: a non-finite number there (a diverged iterate) becomes null.
DIAGNOSTIC_FILES = frozenset({"failure.json"})

#: Subcommands whose ``--out`` names a file rather than a folder.
FILE_OUT_COMMANDS: frozenset = frozenset()  # every --out is a folder


def check_range(name: str, value: float, lo: float, hi: float, *, lo_open=False, hi_open=False):
    """Raise :class:`UserError` naming ``name`` unless ``value`` lies in the stated interval."""
    ok = not (isinstance(value, float) and math.isnan(value))
    if ok:
        ok = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise UserError(f"{name}={_num(value)} is outside the allowed range "
                        f"{left}{_num(lo)}, {_num(hi)}{right}")
    return value


def _num(x) -> str:
    """A bound or value for a message: integers as written, floats to 6 significant digits."""
    if isinstance(x, float):
        return ("inf" if x > 0 else "-inf") if math.isinf(x) else f"{x:.6g}"
    return str(x)


# --------------------------------------------------------------------------- --out
def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (``.`` for a relative path)."""
    p = path
    while True:
        try:
            if p.exists() or p.is_symlink():
                return p
        except OSError:
            pass
        if p.parent == p:
            return p
        p = p.parent


def _probe(folder: Path, option: str, out: Path) -> None:
    """Create and remove a folder in ``folder``; :class:`UserError` if that is impossible."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".gasgrain-probe-", dir=folder))
    except OSError as exc:
        why = exc.strerror or exc.__class__.__name__
        raise UserError(f"{option} {out}: cannot write in {folder} ({why})") from None


def check_out(path, *, file: bool = False, option: str = "--out") -> Path:
    """Check that the output ``path`` (a folder, or a file with ``file=True``) can be created
    and written, before any work starts; return it as a :class:`~pathlib.Path`.

    Raises :class:`UserError` (exit 2) naming ``option`` when the path exists with the wrong
    kind, lies under an existing file, or a folder on the way cannot be written (read-only,
    immutable, a pseudo file system such as ``/sys``). Leaves nothing behind.
    """
    text = os.fspath(path)
    if not str(text).strip() or "\0" in str(text):
        raise UserError(f"{option} {text!r}: not a usable path")
    out = Path(text)
    try:
        exists, is_dir = out.exists(), out.is_dir()
    except OSError as exc:
        raise UserError(f"{option} {out}: cannot be inspected ({exc.strerror or exc})") from None
    if exists and file and is_dir:
        raise UserError(f"{option} {out}: is a folder; give a file name such as {out}/data.csv")
    if exists and not file and not is_dir:
        raise UserError(f"{option} {out}: exists and is not a folder")
    anchor = _existing_ancestor(out.parent)
    if not anchor.is_dir():
        raise UserError(f"{option} {out}: cannot be created, {anchor} is a file, not a folder")
    _probe(anchor, option, out)  # the staging folder lives here
    if exists and is_dir:
        _probe(out, option, out)
    return out


def prepare_out(args) -> None:
    """Check ``args.out`` (if the subcommand has one) with :func:`check_out`."""
    out = getattr(args, "out", None)
    if out is not None:
        check_out(out, file=getattr(args, "command", None) in FILE_OUT_COMMANDS)


def run_command(args) -> int:
    """Run a parsed subcommand: check ``--out``, then ``args.func(args)``; a non-finite result
    prints one line and returns 3 (``main`` handles :class:`UserError` and
    :class:`NotConvergedError`)."""
    prepare_out(args)
    try:
        return args.func(args)
    except NonFiniteOutputError as exc:
        print(f"gasgrain: error: {exc}", file=sys.stderr)
        return NonFiniteOutputError.exit_code


# --------------------------------------------------------------------------- numbers
def _jsonable(obj, *, where: str = "", nonfinite: str = "error"):
    """``obj`` as plain JSON types. A non-finite float is ``"inf"`` under a key of
    :data:`INF_FIELDS`; otherwise ``None`` with ``nonfinite="null"``, else
    :class:`NonFiniteOutputError` naming the key path ``where``."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v, where=f"{where}.{k}" if where else str(k),
                                  nonfinite=nonfinite) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, where=f"{where}[{i}]", nonfinite=nonfinite)
                for i, v in enumerate(obj)]
    if hasattr(obj, "tolist"):
        return _jsonable(obj.tolist(), where=where, nonfinite=nonfinite)
    if isinstance(obj, float) and not math.isfinite(obj):
        key = where.rsplit(".", 1)[-1].split("[", 1)[0]
        if key in INF_FIELDS and obj > 0:
            return "inf"
        if nonfinite == "null":
            return None
        raise NonFiniteOutputError(f"{where or 'value'} is {obj}")
    return obj


def _empty_columns(name: str, header: list[str]) -> set[str]:
    allowed = EMPTY_FIELDS.get(name, frozenset())
    return set(header) if allowed == "*" else set(allowed)


def _check_csv(path: Path, name: str) -> None:
    """Validate one staged CSV (module docstring); rewrite allowed empty cells in place."""
    lines = path.read_text(encoding="utf-8").splitlines()
    header: list[str] | None = None
    empty_ok: set[str] = set()
    changed = False
    for i, line in enumerate(lines):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = next(csv.reader([line]))
        if header is None:
            header = [c.strip() for c in cells]
            empty_ok = _empty_columns(name, header)
            continue
        new = list(cells)
        for j, cell in enumerate(cells):
            try:
                value = float(cell)
            except ValueError:
                continue
            if math.isfinite(value):
                continue
            col = header[j] if j < len(header) else f"#{j + 1}"
            if col in INF_FIELDS and value > 0:
                continue
            if col not in empty_ok:
                raise NonFiniteOutputError(
                    f"{name}: column {col}, line {i + 1} holds {cell.strip()} (a result that "
                    "is not a finite number; nothing was written)")
            new[j] = ""
        if new != cells:
            buf = io.StringIO()
            csv.writer(buf, lineterminator="").writerow(new)
            lines[i] = buf.getvalue()
            changed = True
    if changed:
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _check_npz(path: Path, name: str) -> None:
    import numpy as np

    with np.load(path) as z:
        for key in z.files:
            a = z[key]
            if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
                raise NonFiniteOutputError(f"{name}: array {key} holds non-finite values "
                                           "(nothing was written)")


def _check_json(path: Path, name: str) -> None:
    def bad(token):
        raise NonFiniteOutputError(f"{name}: holds {token} (nothing was written)")

    json.loads(path.read_text(encoding="utf-8"), parse_constant=bad)


def validate_staged(path: Path, name: str) -> None:
    """Check one staged file for non-finite numbers (module docstring)."""
    suffix = Path(name).suffix.lower()
    if suffix == ".csv":
        _check_csv(path, name)
    elif suffix == ".npz":
        _check_npz(path, name)
    elif suffix == ".json":
        _check_json(path, name)


# --------------------------------------------------------------------------- staging
class OutputStage:
    """Collects output files in a temporary folder; :meth:`commit` moves them into ``out``.

    The staging folder is made in the nearest existing ancestor of ``out`` (same file system,
    so each move is an atomic rename), and removed on success and on every failure path.
    """

    def __init__(self, out: str | os.PathLike, *, option: str = "--out"):
        self.out = Path(out)
        self.option = option
        self.names: list[str] = []
        anchor = _existing_ancestor(self.out.parent)
        try:
            self._tmp = Path(tempfile.mkdtemp(prefix=".gasgrain-tmp-", dir=anchor))
        except OSError as exc:
            raise UserError(f"{option} {self.out}: cannot write in {anchor} "
                            f"({exc.strerror or exc})") from None

    def path(self, name: str) -> Path:
        """Temporary path to write ``name`` to (for writers that want a path, e.g. savefig)."""
        self.names.append(name)
        return self._tmp / name

    def write_text(self, name: str, text: str) -> None:
        self.path(name).write_text(text, encoding="utf-8")

    def write_json(self, name: str, obj) -> None:
        """Write ``obj`` as JSON, after the run's provenance block (:func:`._run.provenance`:
        versions, command line, date, resolved scene); non-finite numbers follow the module
        docstring's rules."""
        mode = "null" if name in DIAGNOSTIC_FILES else "error"
        if isinstance(obj, dict):
            from ._run import provenance

            obj = {**provenance(), **obj}
        try:
            doc = _jsonable(obj, nonfinite=mode)
        except NonFiniteOutputError as exc:
            raise NonFiniteOutputError(f"{name}: {exc} (a result that is not a finite "
                                       "number; nothing was written)") from None
        self.write_text(name, json.dumps(doc, indent=2, allow_nan=False) + "\n")

    def commit(self) -> list[Path]:
        """Validate every staged file, then move each into ``out`` (atomic renames); on any
        failure undo the moves, remove new folders and the staging folder, and raise."""
        created: list[Path] = []
        done: list[Path] = []
        try:
            for name in self.names:
                validate_staged(self._tmp / name, name)
            missing = []
            p = self.out
            while not p.exists():
                missing.append(p)
                if p.parent == p:
                    break
                p = p.parent
            for folder in reversed(missing):
                folder.mkdir()
                created.append(folder)
            for name in self.names:
                target = self.out / name
                os.replace(self._tmp / name, target)
                done.append(target)
        except OSError as exc:
            self._undo(done, created)
            raise UserError(f"{self.option} {self.out}: cannot write the results "
                            f"({exc.strerror or exc})") from None
        except BaseException:
            self._undo(done, created)
            raise
        finally:
            self.discard()
        return done

    @staticmethod
    def _undo(done, created) -> None:
        for target in done:
            try:
                target.unlink()
            except OSError:
                pass
        for folder in reversed(created):
            try:
                folder.rmdir()
            except OSError:
                pass

    def discard(self) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
            return False
        self.discard()
        if issubclass(exc_type, OSError):
            raise UserError(f"{self.option} {self.out}: cannot write the results "
                            f"({getattr(exc, 'strerror', None) or exc})") from None
        return False


def remove_stale(out: Path, outputs, written) -> None:
    """Remove the files ``outputs`` of an earlier run in ``out`` that this run did not
    ``written``, so the folder describes one run."""
    for name in outputs:
        if name not in written and (out / name).is_file():
            (out / name).unlink()


def default_out(subcommand: str) -> str:
    return os.path.join(".", "gasgrain-out", subcommand)


class FloatTextError(UserError, argparse.ArgumentTypeError):
    """Text that is not a number :func:`parse_float` accepts. A :class:`UserError` (exit 2);
    as an argparse ``type=`` error argparse prefixes the option (``argument --stokes: ...``)."""


def parse_float(text, *, allow_inf: bool = True, name: str | None = None) -> float:
    """The strict reader :func:`gasgrain.numbers.read_float` for the command line (an option,
    a ``NAME=VALUE`` item); usable as an argparse ``type=``. Raises :class:`FloatTextError`
    (exit 2, one line naming the text)."""
    from ..numbers import read_float

    try:
        return read_float(text, allow_inf=allow_inf, name=name)
    except ValueError as exc:
        raise FloatTextError(str(exc)) from None


def parse_finite_float(text, *, name: str | None = None) -> float:
    """:func:`parse_float` that rejects ``inf`` too (argparse ``type=`` for finite options)."""
    return parse_float(text, allow_inf=False, name=name)


def write_csv(stage: "OutputStage", name: str, columns, *, units=None, comments=()) -> None:
    """Write a table through ``stage``: ``# `` comment lines (``comments``, then one
    ``# units: col [unit], ...`` line for the columns in ``units``), the header row, then one
    row per sample (``%.10g``). ``columns`` is a sequence of ``(name, values)`` in the order
    they are written: the coordinate first. Readers skip lines that start with ``#``."""
    import numpy as np

    names = [c for c, _ in columns]
    table = np.column_stack([np.asarray(v, dtype=float).ravel() for _, v in columns])
    head = [f"# {line}" for line in comments]
    if units:
        head.append("# units: " + ", ".join(f"{c} [{units[c]}]" for c in names if c in units))
    body = io.StringIO()
    np.savetxt(body, table, fmt="%.10g", delimiter=",", header=",".join(names), comments="")
    text = "\n".join(head + [body.getvalue().rstrip("\n")]) + "\n"
    stage.write_text(name, text)
