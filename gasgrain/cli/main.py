"""The ``gasgrain`` console script: one front door with subcommands.

User errors print one line on stderr and exit 2; solves that fail exit 3; never a traceback
for either. Subcommand modules are imported lazily so ``gasgrain --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ._common import NotConvergedError, UserError, run_command


# subcommand name -> module (each has ``add_parser(subparsers)``)
SUBCOMMANDS = {
    "shear": "gasgrain.cli.shear",
    "scenes": "gasgrain.cli.solve",
    "solve": "gasgrain.cli.solve",
    "riser": "gasgrain.cli.riser",
    # inverse problems (each module registers its own subcommands)
    "figure": "gasgrain.cli.figure",
    "sensitivity": "gasgrain.cli.inference",
    "fit": "gasgrain.cli.inference",
    "synth": "gasgrain.cli.inference",
    "sample": "gasgrain.cli.sample",
}


class _Parser(argparse.ArgumentParser):
    """argparse that raises :class:`UserError` instead of printing usage and exiting."""

    def error(self, message):
        sub = self.prog.removeprefix("gasgrain").strip()
        raise UserError(f"{sub}: {message}" if sub else message)


def version_line() -> str:
    """``gasgrain X.Y.Z (jax A.B.C)``: the installed versions, as recorded in every JSON file."""
    from ._run import _versions

    gg, jx = _versions()
    return f"gasgrain {gg} (jax {jx or 'not installed'})"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gasgrain",
        description="Kinetic theory of collisional granular flows in a viscous gas (JAX).",
        epilog="Compiled solvers are kept in a per-user cache (GASGRAIN_CACHE_DIR moves it, "
               "GASGRAIN_NO_CACHE=1 or --no-cache turns it off; see the README).",
    )
    parser.add_argument(
        "--version", action="version", version=version_line(),
        help="print the gasgrain and jax versions and exit")
    parser.add_argument(
        "--no-cache", action="store_true",
        help="do not read or write the persistent compilation cache (every run compiles)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    seen = set()
    for name, module in SUBCOMMANDS.items():
        if module in seen:
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name and exc.name.startswith("gasgrain"):
                continue
            raise
        mod.add_parser(sub)
        seen.add(module)
    for child in _subparsers(parser):  # `gasgrain solve X --no-cache` works too
        child.add_argument("--no-cache", action="store_true", default=argparse.SUPPRESS,
                           help=argparse.SUPPRESS)
    return parser


def _subparsers(parser):
    """Every (nested) subcommand parser below ``parser``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                yield child
                yield from _subparsers(child)


def _what(args) -> str:
    """What a subcommand compiles, for the note printed before the first compilation."""
    cmd = " ".join(str(getattr(args, k)) for k in ("command", "figure", "riser_command")
                   if isinstance(getattr(args, k, None), str))
    scene = getattr(args, "scene", None)
    target = f" of {scene}" if isinstance(scene, str) else ""
    return f"the solver{target} for `gasgrain {cmd}`"


def _start_compilation(args) -> None:
    """Persistent compilation cache on (unless ``--no-cache`` / ``GASGRAIN_NO_CACHE``) and the
    one-line note before the first compilation that the cache cannot serve."""
    from .. import compilation

    if not args.no_cache:
        compilation.enable_cache()
    compilation.announce_compilation(_what(args))


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    from .. import compilation

    compilation.use_fast_xla_flags()  # before anything starts the JAX backend
    from . import _run

    _run.begin(argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 0
        _start_compilation(args)
        result = run_command(args)
        return int(result or 0)
    except UserError as exc:
        print(f"gasgrain: error: {exc}", file=sys.stderr)
        return UserError.exit_code
    except NotConvergedError as exc:
        print(f"gasgrain: {getattr(exc, 'label', 'not converged')}: {exc}", file=sys.stderr)
        return NotConvergedError.exit_code
    except KeyboardInterrupt:
        print("gasgrain: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
