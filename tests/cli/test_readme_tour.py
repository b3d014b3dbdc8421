"""The README's tour runs: every command between ``<!-- tour -->`` and ``<!-- /tour -->`` exits 0.

The commands are read from README.md itself (the fenced block between the markers), so a tour
command that stops working, or a new one that does not work, fails this test. Each command runs
in-process through :func:`gasgrain.cli.main.main` (compiled programs are shared between the
commands, as the persistent cache shares them between a user's runs), from a temporary folder,
so the tour's relative paths (``tour/synth/measured.csv``) resolve as on a user's machine.

Smaller grids, appended to every command that takes ``--set`` (the tour's commands run the
scenes' own grids; the behaviour checked here, exit 0 and the files written, does not depend on
the grid, and these grids keep the test's compile and solve time low):

- ``--set geometry.cells=16`` for every cell scene (1D and 2D);
- ``--set geometry.cells_z=6`` as well for a 2D scene (``geometry.dimensions = 2`` in the scene).

The README's Python block (between ``<!-- tour-python -->`` and ``<!-- /tour-python -->``) is
run too, after the commands (it reads the tour's ``tour/synth/measured.csv``), with the same
grid overrides added to every ``load_scene`` call.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from gasgrain.cli._common import UserError
from gasgrain.cli.main import build_parser, main
from gasgrain.scenes import builtin_scenes, load_scene


README = Path(__file__).resolve().parents[2] / "README.md"

# the grid overrides appended to a command that accepts --set, by the scene's dimension
SMALL_1D = ["geometry.cells=16"]
SMALL_2D = ["geometry.cells=16", "geometry.cells_z=6"]


def _block(text: str, marker: str, lang: str) -> str:
    """The fenced ``lang`` block between ``<!-- marker -->`` and ``<!-- /marker -->``."""
    m = re.search(rf"<!-- {marker} -->(.*?)<!-- /{marker} -->", text, re.S)
    assert m, f"README.md has no <!-- {marker} --> ... <!-- /{marker} --> section"
    fences = re.findall(rf"```{lang}\n(.*?)```", m.group(1), re.S)
    assert len(fences) == 1, f"the {marker} section must hold exactly one ```{lang} block"
    return fences[0]


def tour_commands(text: str) -> list[list[str]]:
    """The tour's commands as argv lists (``gasgrain`` dropped): comments (``# ...``) removed,
    ``\\`` continuation lines joined, one command per remaining line."""
    lines, cur = [], ""
    for raw in _block(text, "tour", "bash").splitlines():
        line = cur + raw
        if line.rstrip().endswith("\\"):
            cur = line.rstrip()[:-1] + " "
            continue
        cur = ""
        argv = shlex.split(line, comments=True)
        if argv:
            lines.append(argv)
    assert not cur, "the tour's last line ends with a continuation"
    for argv in lines:
        assert argv[0] == "gasgrain", f"a tour line that is not a gasgrain command: {argv}"
    return [argv[1:] for argv in lines]


def _parsed(argv: list[str]):
    """``argv`` parsed by the command line's own parser (``None`` for ``--version``/``--help``,
    which exit while parsing, and for a command the parser rejects)."""
    try:
        return build_parser().parse_args(argv)
    except (SystemExit, UserError):  # a bad command: main() reports it, and the test fails
        return None


def _scene_of(argv: list[str]) -> str | None:
    """The scene a command solves, as the command line reads it, when the command takes
    ``--set`` (``figure fig3``'s default scene follows its ``--dimensions``); else None."""
    args = _parsed(argv)
    if args is None or not hasattr(args, "overrides"):
        return None
    scene = getattr(args, "scene", None)
    if scene is None and getattr(args, "dimensions", None) == 1:
        return "microgravity-cell-1d"
    return scene or "microgravity-cell"


def small_grid(argv: list[str]) -> list[str]:
    """``argv`` with the small-grid ``--set`` items appended when the command solves a cell
    scene (see the module docstring)."""
    scene = _scene_of(argv)
    if scene is None:
        return argv
    dims = load_scene(scene).geometry.dimensions
    extra = SMALL_2D if dims == 2 else SMALL_1D
    return argv + [tok for item in extra for tok in ("--set", item)]


def _run(argv):
    """``main(argv)``'s exit code (``--version`` and ``--help`` exit through SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


# ------------------------------------------------------------------ the parser itself
def test_tour_parser_reads_comments_and_continuations():
    text = ("<!-- tour -->\n```bash\n# a comment line\ngasgrain scenes        # list\n"
            "gasgrain fit a b.csv \\\n    --param e   # two lines\n\n```\n<!-- /tour -->\n")
    assert tour_commands(text) == [["scenes"], ["fit", "a", "b.csv", "--param", "e"]]


def test_small_grid_appends_by_dimension():
    assert small_grid(["solve", "microgravity-cell-dilute"])[-2:] == ["--set", SMALL_1D[-1]]
    assert small_grid(["solve", "microgravity-cell"])[-4:] == [
        "--set", SMALL_2D[0], "--set", SMALL_2D[1]]
    assert small_grid(["scenes"]) == ["scenes"]
    assert small_grid(["riser", "eos"]) == ["riser", "eos"]


# ------------------------------------------------------------------ the tour
@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    """Runs the README's tour in one temporary folder: ``(folder, [(argv, exit code), ...])``."""
    import os

    commands = tour_commands(README.read_text(encoding="utf-8"))
    folder = tmp_path_factory.mktemp("tour")
    old = os.getcwd()
    os.chdir(folder)
    try:
        codes = [(argv, _run(small_grid(argv))) for argv in commands]
    finally:
        os.chdir(old)
    return folder, codes


def test_tour_has_the_newcomer_commands():
    """The tour shows a solve, a synthetic measurement and a fit of it (the first hour's path);
    every scene it names is a built-in one."""
    commands = tour_commands(README.read_text(encoding="utf-8"))
    subcommands = [argv[0] for argv in commands]
    for needed in ("scenes", "solve", "synth", "fit"):
        assert needed in subcommands, f"the README tour has no `gasgrain {needed}`"
    for argv in commands:
        scene = _scene_of(argv)
        if scene is not None:
            assert scene in builtin_scenes(), f"tour scene {scene!r} is not built in"


def test_every_tour_command_exits_0(tour):
    _, codes = tour
    failed = [(" ".join(argv), code) for argv, code in codes if code != 0]
    assert not failed, f"README tour commands that did not exit 0: {failed}"


def test_tour_fit_writes_the_fitted_parameters(tour):
    """Each ``fit`` of the tour writes ``fit.json`` with a finite value and standard error for
    every ``--param`` it names."""
    folder, codes = tour
    fits = [argv for argv, _ in codes if argv[0] == "fit"]
    assert fits
    for argv in fits:
        args = _parsed(argv)
        record = json.loads((folder / args.out / "fit.json").read_text())
        names = args.params
        assert names
        for name in names:
            entry = record["params"][name]
            assert entry["value"] is not None and entry["stderr"] is not None
            assert entry["stderr"] > 0


def _synth_of(codes, csv: str):
    """The tour's ``synth`` command whose ``--out`` folder holds ``csv``, or None."""
    for argv, _ in codes:
        if argv[0] == "synth" and Path(csv).parent == Path(_parsed(argv).out):
            return argv
    return None


def test_tour_fit_recovers_the_synthetic_truth(tour):
    """A tour ``fit`` of data that a tour ``synth`` made from the same scene recovers each
    fitted parameter's value in that scene (the truth of the simulated data) within 4
    standard errors: 2 % Gaussian noise, one seed, so a miss this large means the fit or the
    synthetic data are wrong, not unlucky (probability < 1e-4)."""
    from gasgrain.scenes import scene_to_dict
    from gasgrain.scenes.couette.parameters import row

    folder, codes = tour
    checked = 0
    for argv, _ in codes:
        if argv[0] != "fit":
            continue
        args = _parsed(argv)
        synth = _synth_of(codes, args.measured)
        if synth is None or _parsed(synth).scene != args.scene:
            continue
        truth_scene = scene_to_dict(load_scene(args.scene, _parsed(synth).overrides))
        record = json.loads((folder / args.out / "fit.json").read_text())
        for name in args.params:
            param = row(name)
            if param.from_scene is not None or param.size != 1:
                continue
            table, key = param.scene_key.split(".")
            truth = float(truth_scene[table][key])
            entry = record["params"][name]
            assert abs(entry["value"] - truth) < 4 * entry["stderr"], (name, entry, truth)
            checked += 1
    assert checked, "the tour has no fit of its own synthetic data"


def test_tour_sweeps_converge_everywhere(tour):
    """Each ``sensitivity --sweep`` of the tour converges at every sweep point."""
    folder, codes = tour
    sweeps = [_parsed(argv) for argv, _ in codes if argv[0] == "sensitivity"]
    for args in sweeps:
        if args.sweep is None:
            continue
        summary = json.loads((folder / args.out / "summary.json").read_text())
        assert summary["converged"] and all(summary["converged"]), summary["converged"]


def test_tour_python_block_runs(tour, monkeypatch):
    """The README's Python block runs (after the commands, in their folder) with the small
    grids added to every ``load_scene`` call."""
    import gasgrain.scenes
    import gasgrain.scenes.spec as spec

    folder, _ = tour
    original = spec.load_scene

    def load_small(name, overrides=()):
        dims = original(name, list(overrides)).geometry.dimensions
        return original(name, list(overrides) + (SMALL_2D if dims == 2 else SMALL_1D))

    monkeypatch.setattr(spec, "load_scene", load_small)
    monkeypatch.setattr(gasgrain.scenes, "load_scene", load_small)
    monkeypatch.chdir(folder)
    code = _block(README.read_text(encoding="utf-8"), "tour-python", "python")
    namespace: dict = {}
    exec(compile(code, "README.md (tour-python)", "exec"), namespace)  # noqa: S102
    assert namespace["result"].converged
