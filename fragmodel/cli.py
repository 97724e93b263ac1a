"""The ``fragmodel`` command: one argparse tree, each subpackage adds its own subcommands.

Exit status: 0 on success, 2 on bad input (refused mesh, bad configuration), with one clear
line on stderr and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Each module here defines ``register(subparsers)`` adding its subcommands; a subcommand sets
# ``func`` (called with the parsed args, returns the exit status).
_COMMAND_MODULES = (
    "fragmodel.geometry.cli",
    "fragmodel.aero.cli",
    "fragmodel.flight.cli",
    "fragmodel.ensemble.cli",
    "fragmodel.hazard.cli",
)


class UserError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line usage error (exit 2), like every other refusal of ours."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def no_abbreviations(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Refuse abbreviated long options in ``parser`` and every subcommand parser below it
    (``allow_abbrev = False``): with abbreviations on, ``aero summary --mach 1`` silently meant
    ``--mach-index 1`` while ``aero eval --mach`` takes a Mach number (issue 25, item 5). One
    meaning per option name: an abbreviation is "unrecognized arguments"."""
    parser.allow_abbrev = False
    for action in parser._actions:  # argparse keeps the subparsers here (no public accessor)
        if isinstance(action, argparse._SubParsersAction):
            for child in set(action.choices.values()):
                no_abbreviations(child)
    return parser


def reader_gone() -> int:
    """stdout's reader went away (``... | head``): no traceback. The rest of the output goes to
    /dev/null, so that the interpreter's last flush is quiet too; the exit status is 141
    (128 + SIGPIPE), what a shell tool stopped by the broken pipe gives (issue 25, item 9)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor behind stdout: nothing left to quieten
        pass
    return 141


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fragmodel",
        description="Fragment trajectory model: mass properties, aerodynamic coefficient tables, "
                    "6DOF trajectories and Monte Carlo studies. SI units inside; units at the "
                    "edges are named in every option.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return no_abbreviations(parser)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a broken pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        return reader_gone()
    except (UserError, ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"fragmodel {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fragmodel: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
