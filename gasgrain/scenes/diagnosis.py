"""Failure reports that tell the truth: name how a steady solve failed, from what it left.

A pure function of what any of the Newton solvers returns (:mod:`gasgrain.solver.newton`:
outcome code, accepted steps, residual history, the last finite iterate) and of the scene's
bounds; no JAX, no model. The Couette scenes (1D and 2D) call :func:`diagnose` to fill
``failure.json`` and the one-line message of ``gasgrain solve``:

- the **failure mode** comes from the solver's outcome, not from the state: ``nonfinite``
  (the residual or the Newton direction overflowed, or an accepted step raised the residual
  by more than ``BLOWUP_FACTOR``: the iterate is then finite but meaningless),
  ``line_search`` (no acceptable step: Newton is lost, more steps will not help),
  ``step_budget`` (the step limit was reached; the history says whether it was still
  converging or had stalled), and ``bounds`` (the last finite iterate left the physical
  domain, e.g. nu >= 1 or T <= 0 — not a diagnosis of the flow);
- the **physical reading** (``jammed``: nu close to random close packing with T collapsing,
  where kinetic theory has no steady collisional state) is offered only when the judged iterate
  is finite, inside the domain, and the solver did not overflow on the way;
- the **suggestions** of :func:`diagnose` are the ones it can make concrete from the record
  alone: ``--set numerics.max_steps=N`` (N from the geometric rate of the residual's tail),
  only when the residual was still falling geometrically. What the record shows but cannot
  fix (a jam, an overflow, a stall) is a note.

Advice that works
-----------------
:class:`Advice` is one suggestion as the command line carries it out: ``--set`` items and
options (``--allow-packing``, ``--start-from DIR``), and, for a warm start, the run that makes
the neighbour first. :func:`search_advice` builds the advice of one failed or jammed solve by
trying each candidate with a caller's ``trial`` function (a solve of the scene with the
``--set`` items added; :func:`gasgrain.scenes.couette.advice.advise` supplies it) and keeps
only those that converge to a state below the packing limit (``--allow-packing`` writes
the solution by definition; ``numerics.max_steps`` needs only to converge, and is given
untried, ``checked`` false, where the caller does not let trials compile another solver).
The kinds (:data:`ADVICE_KINDS`) and the failures that produce them:

- ``raise_stokes`` (a jammed solution; a turning point of the Stokes continuation):
  ``--set flow.stokes=X``, the first value of a ladder above the case's St (or above the last
  St the continuation reached) that converges below packing;
- ``lower_nu_mean`` (a jammed solution): ``--set flow.nu_mean=X``, the first of a ladder
  below the case's nu_mean that converges below packing;
- ``g0_torquato`` (a jammed solution with Carnahan-Starling's g0, which stays finite at
  packing): ``--set material.g0=torquato``, when that converges below packing;
- ``gas_momentum`` (a turning point without gas momentum): ``--set
  effects.gas_momentum=true``, when that converges below packing;
- ``max_steps`` (the step budget ran out while the residual fell geometrically);
- ``start_from`` (no converged solve and no turning point: a cold start that fails in a
  scene whose parameters differ from a base scene that converges): solve the base scene
  (or the point halfway to it) first, then ``--start-from`` its folder;
- ``allow_packing`` (a jammed solution): ``--allow-packing``.

Suggestions that did not survive a test of this kind are not made: "make the walls less
dissipative" (the dense cell's nu stays 0.639 with bumps.e = 0.95 and bumps.mu = 0), "refine
geometry.cells" (neither the turning point of the dilute cell nor the failing dry cell at
e = 0.6 moves with 2x the cells) and a bare "continue from a converged neighbour"
(``start_from`` names the neighbour instead).

Every number in the report is finite (the README's rule for files): the residual history
keeps its finite entries and the position of the first non-finite one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["Diagnosis", "diagnose", "MODES", "history_trend", "blowup_step", "Advice",
           "ADVICE_KINDS", "AdviceCase", "Trial", "search_advice", "steps_needed"]

#: Outcome codes of the Newton solvers -> failure mode (the text of ``RESULTS``, or its name).
MODES = {
    "max_steps_reached": "step_budget",
    "nonfinite": "nonfinite",
    "line_search_failed": "line_search",
    "The maximum number of Newton steps was reached before convergence.": "step_budget",
    "The residual or the Newton direction became non-finite (NaN/inf).": "nonfinite",
    "The line search found no acceptable step above `min_step`.": "line_search",
    "successful": "converged",
    "": "converged",
}

#: nu within this fraction of packing counts as jammed (with T collapsing there).
JAM_FRACTION = 0.99
#: T/dU² below this in the densest cell counts as a collapsing temperature.
T_COLLAPSE = 1e-8
#: An accepted step whose residual exceeds the best one before it by this factor blew up: the
#: solver accepts any finite trial in its pseudo-time phase, so an iterate can be finite and
#: still meaningless (residual 1e111); from that step on nothing is read from the state.
BLOWUP_FACTOR = 1e6


@dataclass(frozen=True)
class Diagnosis:
    """What :func:`diagnose` found; ``to_dict`` is JSON-ready (finite numbers only)."""

    mode: str  # converged | step_budget | line_search | nonfinite | bounds
    message: str  # one line: the mode in words, with step counts and residuals
    suggestions: list[str]
    trend: str  # converging | stalled | diverging | unknown
    steps: int
    max_steps: int
    residual_history: list[float]  # finite entries, in order
    first_nonfinite_step: int | None
    blowup_step: int | None = None
    jammed: bool = False
    jam_location: float | None = None
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def history_trend(history: Sequence[float], window: int = 4) -> str:
    """``converging`` when the last ``window`` accepted steps cut the residual by more than
    2x each on average (Newton's tail, or a steady linear phase), ``stalled`` when they cut it
    by less than 10 % in all, ``diverging`` when it grew, else ``unknown``."""
    h = [float(x) for x in history if math.isfinite(float(x)) and float(x) > 0]
    if len(h) < 2:
        return "unknown"
    tail = h[-(window + 1):]
    ratio = tail[-1] / tail[0]
    per_step = ratio ** (1.0 / (len(tail) - 1))
    if ratio > 1.0:
        return "diverging"
    if per_step < 0.5:
        return "converging"
    if ratio > 0.9:
        return "stalled"
    return "unknown"


def _finite_history(history) -> tuple[list[float], int | None]:
    h = np.asarray(history, dtype=float).ravel()
    # the solver pads unused entries with NaN after the last accepted step; an overflow shows
    # as inf (or NaN) before the padding
    finite = [float(x) for x in h if math.isfinite(x)]
    bad = [k for k, x in enumerate(h) if np.isinf(x)]
    return finite, (bad[0] if bad else None)


def blowup_step(history: Sequence[float], factor: float = BLOWUP_FACTOR) -> int | None:
    """First step whose finite residual exceeds ``factor`` times the best one before it."""
    best = math.inf
    for k, x in enumerate(history):
        x = float(x)
        if not math.isfinite(x):
            continue
        if x > factor * best:
            return k
        best = min(best, x)
    return None


def diagnose(
    result: str,
    *,
    steps: int,
    max_steps: int,
    residual_history: Sequence[float],
    nu=None,
    T=None,
    r=None,
    packing: float = 0.64,
    tol: float | None = None,
) -> Diagnosis:
    """Diagnose one steady solve.

    Parameters
    ----------
    result : str
        The solver's outcome: a ``RESULTS`` name (``"max_steps_reached"``, ``"nonfinite"``,
        ``"line_search_failed"``, ``"successful"``) or its message text.
    steps, max_steps : int
        Accepted Newton steps, and the budget (``numerics.max_steps``).
    residual_history : sequence of float
        ``||F||_inf`` after each accepted step (NaN padding allowed).
    nu, T, r : array_like, optional
        Solid fraction, temperature (in dU²) and position (r/d) of the **last finite
        iterate** the solver returned (any shape; r matches nu). Omit them if unknown.
    packing : float
        Random close packing of the scene's g0 (jam threshold ``JAM_FRACTION * packing``).
    tol : float, optional
        The convergence tolerance, quoted in the message.
    """
    mode = MODES.get(str(result), "step_budget" if "step" in str(result) else "nonfinite")
    hist, first_bad = _finite_history(residual_history)
    blown = blowup_step(hist)
    trend = "diverging" if blown is not None else history_trend(hist)
    last = hist[-1] if hist else None
    notes: list[str] = []
    res_txt = f"residual {last:.3g}" if last is not None else "no finite residual"
    tol_txt = f" (tolerance {tol:g})" if tol else ""

    state_ok, jammed, where = True, False, None
    if nu is not None:
        nu_a = np.asarray(nu, dtype=float)
        t_a = None if T is None else np.asarray(T, dtype=float)
        finite = bool(np.all(np.isfinite(nu_a))) and (t_a is None or bool(np.all(np.isfinite(t_a))))
        inside = finite and bool(np.all((nu_a > 0) & (nu_a < packing))) and (
            t_a is None or bool(np.all(t_a > 0)))
        state_ok = inside
        if not finite:
            notes.append("the returned iterate holds non-finite values: it is not judged")
        elif blown is not None:
            state_ok = False
            notes.append(f"the residual blew up at step {blown} ({hist[blown - 1]:.3g} -> "
                         f"{hist[blown]:.3g}): the last iterate is finite but not a state of "
                         "the flow, so no physical reading is drawn from it")
        elif not inside:
            k = int(np.argmax(nu_a)) if np.max(nu_a) >= packing else int(np.argmin(nu_a))
            notes.append(f"the last finite iterate left the physical domain (nu = "
                         f"{nu_a.ravel()[k]:.3f} with packing {packing:g}"
                         + (", or T <= 0" if t_a is not None else "") + "): it is not a "
                         "state of the flow, so no physical reading is drawn from it")
        elif mode != "nonfinite":
            k = int(np.argmax(nu_a))
            t_low = t_a is None or float(t_a.ravel()[k]) < T_COLLAPSE or trend == "stalled"
            if float(nu_a.ravel()[k]) > JAM_FRACTION * packing and t_low:
                jammed = True
                if r is not None:
                    where = float(np.asarray(r, dtype=float).ravel()[k])
    if mode in ("step_budget", "line_search") and blown is not None:
        mode = "nonfinite"
    if mode in ("step_budget", "line_search") and nu is not None and not state_ok:
        mode = "bounds"

    at = f"after {steps} of {max_steps} Newton steps"
    if mode == "converged":
        message = f"converged {at.replace('after', 'in')}, {res_txt}"
    elif mode == "nonfinite":
        if blown is not None:
            message = (f"Newton diverged: the residual blew up at step {blown} "
                       f"({hist[blown - 1]:.3g} -> {hist[blown]:.3g}) and then overflowed ({at})")
        else:
            step = f" at step {first_bad}" if first_bad is not None else ""
            message = (f"the residual or the Newton direction overflowed{step} ({at}; last "
                       f"finite {res_txt})")
    elif mode == "line_search":
        message = f"the line search found no acceptable step {at} ({res_txt}{tol_txt})"
    elif mode == "bounds":
        message = f"the iterate left the physical domain {at} ({res_txt}{tol_txt})"
    else:
        message = f"the step budget ran out: {at} ({res_txt}{tol_txt}, {trend})"

    s: list[str] = []
    if jammed:
        loc = f" near r/d = {where:.4g}" if where is not None else ""
        notes.insert(0, f"the cell jams{loc} (nu -> {float(np.max(nu)):.3f}, packing "
                        f"{packing:g}): kinetic theory has no steady collisional state there")
    if mode == "step_budget" and trend == "converging":
        n = steps_needed(hist, tol, max_steps)
        s.append(f"--set numerics.max_steps={n}: the residual was still falling "
                 f"geometrically; {max_steps} steps were not enough")
    if mode == "nonfinite":
        notes.append("the overflow came from the solve, not from the state it reached: no "
                     "physical conclusion is drawn from the last iterate")
    if mode == "step_budget" and trend == "stalled" and not jammed:
        notes.append("Newton stagnates: there may be no steady state near this scene (the "
                     "fluctuation-energy balance: production must be able to match "
                     "dissipation)")
    if mode == "converged":
        s = []
    return Diagnosis(mode=mode, message=message, suggestions=s, trend=trend, steps=int(steps),
                     max_steps=int(max_steps), residual_history=hist,
                     first_nonfinite_step=first_bad, blowup_step=blown, jammed=jammed,
                     jam_location=where, notes=notes)


def steps_needed(history: Sequence[float], tol: float | None, max_steps: int) -> int:
    """A Newton budget for a rerun of a solve that ran out of steps while converging: the
    steps it took, twice the steps its last rate (the geometric mean over the last four)
    still needs to reach ``tol``, and 10 more, rounded up to a multiple of 10 (at least twice
    ``max_steps``)."""
    h = [float(x) for x in history if math.isfinite(float(x)) and float(x) > 0]
    tol = float(tol) if tol else 1e-10
    need = max_steps
    if len(h) >= 2 and h[-1] > tol:
        tail = h[-5:]
        rate = (tail[-1] / tail[0]) ** (1.0 / (len(tail) - 1))
        if 0 < rate < 1:
            need = max_steps + 2 * math.ceil(math.log(h[-1] / tol) / math.log(1 / rate)) + 10
    return int(10 * math.ceil(max(need, 2 * max_steps) / 10))


#: Advice kinds -> the failures that produce them (module docstring).
ADVICE_KINDS = {
    "raise_stokes": "a jammed solution, or a turning point of the Stokes continuation",
    "lower_nu_mean": "a jammed solution",
    "g0_torquato": "a jammed solution with the Carnahan-Starling g0",
    "gas_momentum": "a turning point of the Stokes continuation without gas momentum",
    "max_steps": "the step budget ran out while the residual fell geometrically",
    "start_from": "a failed cold start in a scene whose base scene converges",
    "allow_packing": "a jammed solution",
}

#: Factors of St tried above the case's (a jammed solution) ...
STOKES_LADDER = (1.25, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0)
#: ... above the last St the continuation reached (a turning point) ...
FOLD_STOKES_LADDER = (1.0, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0)
#: ... and of nu_mean below the case's (a jammed solution).
NU_MEAN_LADDER = (0.9, 0.8, 0.7, 0.5)


@dataclass(frozen=True)
class Advice:
    """One suggestion as the command line carries it out.

    ``set``: ``--set`` items; ``options``: other options (``--allow-packing``,
    ``--start-from DIR``); ``first``: for ``start_from``, the ``--set`` items of the run that
    makes the neighbour (written to ``DIR``) before this one; ``why``: what the check found;
    ``checked``: whether a solve with it was tried (:func:`search_advice`)."""

    kind: str
    why: str
    set: tuple[str, ...] = ()
    options: tuple[str, ...] = ()
    first: tuple[str, ...] | None = None
    checked: bool = True

    def args(self) -> list[str]:
        """The arguments to add to the failed command line."""
        return [a for item in self.set for a in ("--set", item)] + list(self.options)

    def first_args(self) -> list[str] | None:
        """The arguments to add to the failed command line for the neighbour's run (its
        ``--set`` items and ``--out DIR``), or None."""
        if self.first is None:
            return None
        out = self.options[self.options.index("--start-from") + 1]
        return [a for item in self.first for a in ("--set", item)] + ["--out", out]

    @property
    def text(self) -> str:
        cmd = " ".join(self.args())
        if self.first is not None:
            return (f"solve with {' '.join(self.first_args())} first (it converges), then "
                    f"rerun with {cmd}: {self.why}")
        return f"{cmd}: {self.why}"

    def to_dict(self) -> dict:
        return dict(kind=self.kind, text=self.text, args=self.args(),
                    first_args=self.first_args(), checked=self.checked)


@dataclass(frozen=True)
class Trial:
    """What a caller's trial solve found: converged, at the packing limit, the largest nu,
    the Newton steps, and an opaque ``state`` a later trial may start from."""

    ok: bool
    packing: bool = False
    nu_max: float | None = None
    steps: int | None = None
    state: object = None


@dataclass(frozen=True)
class AdviceCase:
    """The facts :func:`search_advice` needs about one failed or jammed solve.

    ``mode``: ``"packing"`` (converged, jammed) or a :class:`Diagnosis` mode; ``fold_stokes``:
    the last St the Stokes continuation reached when a step of a few per cent from it failed
    (a turning point), else None; ``suggestions``: :func:`diagnose`'s (``max_steps``);
    ``neighbours``: ``--set`` item lists that take the scene toward a base scene that may
    converge (the base first), for ``start_from``; ``start_dir``: the folder the neighbour's
    run writes; ``structural``: whether trials may change what the solver is compiled for
    (g0, effects, numerics.max_steps); ``max_trials``: the most trial solves."""

    mode: str
    stokes: float
    nu_mean: float
    g0: str
    dry: bool
    gas_momentum: bool
    packing_limit: float
    fold_stokes: float | None = None
    suggestions: tuple[str, ...] = ()
    neighbours: tuple[tuple[str, ...], ...] = ()
    start_dir: str = "start"
    structural: bool = True
    max_trials: int = 16


def _round_sig(x: float, digits: int, up: bool) -> float:
    """``x`` rounded up (or down) to ``digits`` significant digits."""
    if x == 0 or not math.isfinite(x):
        return x
    scale = 10 ** (math.floor(math.log10(abs(x))) - digits + 1)
    q = x / scale
    q = math.ceil(q - 1e-9) if up else math.floor(q + 1e-9)
    return float(f"{q * scale:.{digits}g}")


def search_advice(case: AdviceCase, trial) -> list[Advice]:
    """The advice of one failed or jammed solve, each kind tried before it is given.

    ``trial(items, start)`` solves the failed scene with the ``--set`` ``items`` added,
    cold (``start`` None, as the command line does) or from the ``state`` of an earlier
    :class:`Trial` (``--start-from``), and returns a :class:`Trial`. At most
    ``case.max_trials`` trials run; kinds whose trials do not fit are not given.
    """
    budget = [case.max_trials]

    def run(items, start=None):
        if budget[0] <= 0:
            return None
        budget[0] -= 1
        return trial(list(items), start)

    def good(t):
        return t is not None and t.ok and not t.packing

    bound = (1 - 1e-2) * case.packing_limit
    below = "converges below the packing limit"

    def found(t):
        return f"{below} (nu_max {t.nu_max:.3f} < {bound:.3g})" if t.nu_max is not None \
            else below

    advice: list[Advice] = []
    jam = case.mode == "packing"
    fold = case.fold_stokes is not None
    if (jam or fold) and not case.dry and math.isfinite(case.stokes):
        base, ladder = (case.fold_stokes, FOLD_STOKES_LADDER) if fold else (case.stokes,
                                                                            STOKES_LADDER)
        for f in ladder:
            st = _round_sig(base * f, 2, up=True)
            t = run([f"flow.stokes={st:g}"])
            if good(t):
                why = (f"no steady state on the branch continued from the dry cell below "
                       f"St ~ {case.fold_stokes:.3g} (a turning point); St = {st:g} {found(t)}"
                       if fold else f"St = {st:g} {found(t)}")
                advice.append(Advice("raise_stokes", why, (f"flow.stokes={st:g}",)))
                break
    if jam:
        for f in NU_MEAN_LADDER:
            nm = _round_sig(case.nu_mean * f, 2, up=False)
            t = run([f"flow.nu_mean={nm:g}"])
            if good(t):
                advice.append(Advice("lower_nu_mean", f"nu_mean = {nm:g} {found(t)}",
                                     (f"flow.nu_mean={nm:g}",)))
                break
        if case.structural and case.g0 == "carnahan_starling":
            t = run(["material.g0=torquato"])
            if good(t):
                advice.append(Advice("g0_torquato", "Torquato's g0 diverges at random close "
                                     f"packing; with it the cell {found(t)}",
                                     ("material.g0=torquato",)))
    if fold and case.structural and not case.gas_momentum and not case.dry:
        t = run(["effects.gas_momentum=true"])
        if good(t):
            advice.append(Advice("gas_momentum", "with the gas momentum equation the gas "
                                 f"carries part of the shear; the cell {found(t)}",
                                 ("effects.gas_momentum=true",)))
    for s in case.suggestions:
        if s.startswith("--set numerics.max_steps="):
            head, _, why = s.partition(": ")
            item = head.split()[1]
            if case.structural:
                t = run([item])
                if t is not None and t.ok:
                    advice.append(Advice("max_steps", f"{why}; with {item.split('=')[1]} it "
                                         f"converges in {t.steps} steps", (item,)))
            else:
                advice.append(Advice("max_steps", why, (item,), checked=False))
    if not jam and not fold and case.mode != "converged" and not advice:
        for items in case.neighbours:
            t = run(items)
            if not good(t):
                continue
            w = run([], t.state)
            if w is not None and w.ok:
                why = (f"the neighbour ({', '.join(items)}) converges cold, and this scene "
                       f"converges from it in {w.steps} Newton steps")
                opts = ("--start-from", case.start_dir)
                if w.packing:
                    why += " (to a state at the packing limit, which --allow-packing writes)"
                    opts += ("--allow-packing",)
                advice.append(Advice("start_from", why, (), opts, first=tuple(items)))
                break
    if jam:
        advice.append(Advice("allow_packing", "writes the solution anyway, with the "
                             "violation recorded in summary.json and on stderr", (),
                             ("--allow-packing",)))
    return advice
