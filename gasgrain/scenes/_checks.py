"""Typed, range-checked fields for the scene tables (private machinery of :mod:`.spec`).

Each field of a scene table is declared with one of the helpers below (:func:`real`,
:func:`integer`, :func:`flag`, :func:`choice`, :func:`reals`). The helper stores a :class:`Rule`
in the dataclass field's metadata; :class:`Table.__post_init__` then coerces every value
(int -> float, list -> tuple) and checks its type and range, raising :class:`SceneError` with a
single line that names the dotted key (``material.e``) and the allowed range or choices.

Pure Python, no JAX: scenes are static configuration, loaded before anything is traced.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from typing import Any, ClassVar

from ..numbers import INF_WORDS as _INF_WORDS


__all__ = ["SceneError", "Rule", "Table", "real", "integer", "flag", "choice", "reals", "suggest",
           "OverflowedFloat", "parse_float_text", "check_speeds", "check_problem_size",
           "estimate_solve_bytes", "MAX_SPEED_OVER_DU"]


class SceneError(ValueError):
    """A scene that cannot be built: one line naming the dotted key and what is allowed.

    ``key`` holds the dotted key at fault (``"material.e"``), or ``None`` for file-level errors.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


class OverflowedFloat(float):
    """A number written in finite form (``1e400``) that overflowed to inf when read.

    Only the literal ``inf`` means infinity in a scene (``flow.stokes = inf`` is the dry cell);
    a :class:`Rule` rejects this value naming its key, instead of reinterpreting it.
    """

    def __new__(cls, text: str):
        self = super().__new__(cls, math.copysign(math.inf, -1.0 if text.lstrip().startswith(
            "-") else 1.0))
        self.text = text.strip()
        return self




def parse_float_text(text: str) -> float:
    """``float(text)`` (TOML's ``_`` digit separators allowed); a finite-looking number that
    overflows comes back as an :class:`OverflowedFloat` (``parse_float`` of :mod:`tomllib`)."""
    value = float(text.replace("_", ""))
    if math.isinf(value) and text.strip().lower() not in _INF_WORDS:
        return OverflowedFloat(text)
    return value


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


def suggest(word: str, candidates) -> str:
    """`` (did you mean 'x'?)`` for the nearest candidate (difflib), or an empty string."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


@dataclasses.dataclass(frozen=True)
class Rule:
    """How one scene field is typed and bounded (``kind``: real, int, bool, choice, reals)."""

    kind: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] = ()
    length: int = 0
    doc: str = ""

    def describe(self) -> str:
        """The allowed values in words, e.g. ``(0, 0.6)`` or ``one of: a, b``."""
        if self.kind in ("real", "int"):
            left = "(" if self.lo_open or math.isinf(self.lo) else "["
            hi_closed = (self.allow_inf and math.isinf(self.hi)) or not (
                self.hi_open or math.isinf(self.hi)
            )
            right = "]" if hi_closed else ")"
            return f"{left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}"
        if self.kind == "choice":
            return "one of: " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        return f"a list of {self.length} finite numbers"

    def _in_range(self, x: float) -> bool:
        lo_ok = x > self.lo if self.lo_open else x >= self.lo
        hi_ok = x < self.hi if self.hi_open else x <= self.hi
        return lo_ok and hi_ok

    def coerce(self, key: str, value: Any) -> Any:
        """Return ``value`` in canonical form, or raise :class:`SceneError` naming ``key``."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise SceneError(f"{key} must be true or false, got {_show(value)}", key)
            return value
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                hint = suggest(value, self.choices) if isinstance(value, str) else ""
                raise SceneError(
                    f"{key}={_show(value)} is not {self.describe()}{hint}", key
                )
            return value
        if self.kind == "reals":
            if not isinstance(value, (list, tuple)) or len(value) != self.length:
                raise SceneError(f"{key} must be {self.describe()}, got {_show(value)}", key)
            out = tuple(self._number(f"{key}[{i}]", v) for i, v in enumerate(value))
            for i, v in enumerate(out):
                if not math.isfinite(v):
                    raise SceneError(f"{key}[{i}]={_fmt(v)} must be finite", key)
            return out
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise SceneError(f"{key} must be an integer, got {_show(value)}", key)
            if not self._in_range(value):
                raise SceneError(
                    f"{key}={value} is outside the allowed range {self.describe()}"
                    f"{self._why()}", key
                )
            return int(value)
        x = self._number(key, value)
        bad = math.isnan(x) or (math.isinf(x) and not (self.allow_inf and x > 0))
        if bad or not self._in_range(x):
            raise SceneError(
                f"{key}={_fmt(x)} is outside the allowed range {self.describe()}{self._why()}",
                key,
            )
        return x

    def _why(self) -> str:
        return f" ({self.doc})" if self.doc else ""

    def _number(self, key: str, value: Any) -> float:
        if isinstance(value, OverflowedFloat):
            why = f" ({self.doc})" if self.allow_inf and self.doc else ""
            raise SceneError(f"{key}={value.text} overflows a float64 (largest 1.8e308); "
                             f"only the literal inf means infinity{why}", key)
        if isinstance(value, str) and self.allow_inf and value.strip().lower() in (
            "inf", "+inf", "infinity"
        ):
            return math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{key} must be a number, got {_show(value)}", key)
        return float(value)


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    return repr(value)


def real(default: float, lo=-math.inf, hi=math.inf, *, lo_open=False, hi_open=False,
         allow_inf=False, why: str = ""):
    """A float field; ``allow_inf`` admits +inf (``stokes = inf``). ``why`` explains the bound."""
    rule = Rule("real", float(lo), float(hi), lo_open, hi_open, allow_inf, doc=why)
    return dataclasses.field(default=default, metadata={"rule": rule})


def integer(default: int, lo=-math.inf, hi=math.inf, *, why: str = ""):
    """An integer field in ``[lo, hi]``."""
    return dataclasses.field(default=default, metadata={"rule": Rule("int", lo, hi, doc=why)})


def flag(default: bool):
    """A boolean field."""
    return dataclasses.field(default=default, metadata={"rule": Rule("bool")})


def choice(default: str, *choices: str):
    """A string field restricted to ``choices``."""
    return dataclasses.field(default=default, metadata={"rule": Rule("choice", choices=choices)})


def reals(default: tuple[float, ...]):
    """A fixed-length tuple of finite floats (TOML list)."""
    rule = Rule("reals", length=len(default))
    return dataclasses.field(default=tuple(default), metadata={"rule": rule})


class Table:
    """Mixin for one frozen TOML table: coerces and checks every field after ``__init__``.

    Subclasses are ``@dataclasses.dataclass(frozen=True)`` and set the class variable ``table``
    (the TOML table name); they may add cross-field checks in ``_check``.
    """

    table: ClassVar[str] = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            rule = f.metadata["rule"]
            value = rule.coerce(f"{self.table}.{f.name}", getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self._check()

    def _check(self) -> None:
        """Cross-field checks within the table (override where needed)."""

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def rules(cls) -> dict[str, Rule]:
        return {f.name: f.metadata["rule"] for f in dataclasses.fields(cls)}


# --------------------------------------------------------------------------- cross-field bounds
#: Largest |speed| / ΔU of any boundary. Speeds are measured in ΔU = |inner − outer|: beyond
#: this, nearly equal wall speeds have lost the digits of ΔU (and a side wall moves at a
#: million times the shear speed).
MAX_SPEED_OVER_DU = 1e6


def check_speeds(speeds: dict[str, float], delta: float) -> None:
    """Bound boundary speeds so that ΔU = |``delta``| is finite and carries its digits.

    ``speeds`` maps dotted keys to values; raises :class:`SceneError` naming the key.
    """
    du = abs(delta)
    if not math.isfinite(du):
        raise SceneError(
            "flow.inner_speed - flow.outer_speed overflows a float64: give the speeds in a "
            "smaller unit (only their difference, the velocity unit, matters)", "flow.outer_speed")
    for key, v in speeds.items():
        if abs(v) > MAX_SPEED_OVER_DU * du:
            raise SceneError(
                f"{key}={_fmt(v)} is {abs(v) / du:.3g} times dU = |flow.inner_speed - "
                f"flow.outer_speed| = {_fmt(du)}; at most {MAX_SPEED_OVER_DU:g} (speeds are "
                "measured in dU; nearly equal wall speeds lose the digits of dU)", key)


# Memory model of a steady solve (measured on the 1D cell: 0.8 GiB at 1000-8000 cells, 0.96 GiB
# at 100000, i.e. about 1.9 KB per cell above the JAX/XLA base; doubled here for margin). In
# 2D each radial column is one dense block of M = 4 (cells_z + 2) + 1 unknowns: the
# block-tridiagonal Jacobian and its factorisation hold about 10 M^2 float64 per column.
_BASE_BYTES = 1.0 * 2**30
_BYTES_PER_CELL = 4096.0
_MEMORY_SHARE = 0.8


def estimate_solve_bytes(cells: int, cells_z: int = 0) -> float:
    """Rough peak memory of a steady solve, bytes (``cells_z = 0``: the 1D profile)."""
    if cells_z <= 0:
        return _BASE_BYTES + _BYTES_PER_CELL * cells
    m = 4 * (cells_z + 2) + 1
    return _BASE_BYTES + cells * (10.0 * m * m * 8.0 + _BYTES_PER_CELL * cells_z)


def _machine_bytes() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return 16.0 * 2**30


def check_problem_size(cells: int, cells_z: int = 0) -> None:
    """Reject a grid whose estimated memory (:func:`estimate_solve_bytes`) exceeds 80 % of
    this machine's memory, before anything is built; the message gives the largest grid."""
    need = estimate_solve_bytes(cells, cells_z)
    limit = _MEMORY_SHARE * _machine_bytes()
    if need <= limit:
        return
    per = estimate_solve_bytes(1, cells_z) - _BASE_BYTES
    n_max = max(int((limit - _BASE_BYTES) // per), 0)
    grid = f"geometry.cells={cells}" + (f" x geometry.cells_z={cells_z}" if cells_z else "")
    raise SceneError(
        f"{grid}: the solve needs about {need / 2**30:.3g} GiB (estimate), more than "
        f"{limit / 2**30:.3g} GiB (80 % of this machine's memory); use at most "
        f"geometry.cells={n_max}" + (" at this cells_z" if cells_z else ""), "geometry.cells")
