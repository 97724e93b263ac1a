"""Command-line conventions of issue 25. Item 5: no argparse abbreviations in either command
(``fragmodel aero summary --mach 1`` used to mean ``--mach-index 1`` silently, while ``aero eval
--mach`` takes a Mach number): every parser of ``fragmodel`` and ``fragcat`` refuses an
abbreviated option. Item 9: a reader that goes away (``| head``) gives no traceback (both
commands end through ``fragmodel.cli.reader_gone``)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest


def _parsers(parser: argparse.ArgumentParser, path: str = ""):
    yield path or parser.prog, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _parsers(child, f"{path} {name}".strip())


def _trees():
    from fragmodel.cli import build_parser as fragmodel_parser
    from services.api.cli import build_parser as fragcat_parser

    return {"fragmodel": fragmodel_parser(), "fragcat": fragcat_parser()}


@pytest.mark.parametrize("command", ["fragmodel", "fragcat"])
def test_every_parser_refuses_abbreviations(command):
    parsers = list(_parsers(_trees()[command]))
    assert len(parsers) > 10
    allowing = [name for name, p in parsers if p.allow_abbrev]
    assert not allowing, f"{command}: these parsers still take abbreviated options: {allowing}"


def test_mach_is_not_mach_index():
    r = subprocess.run(
        [str(Path(sys.executable).parent / "fragmodel"), "aero", "summary", "t.npz", "--mach", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "unrecognized arguments: --mach 1" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_closed_pipe_is_no_traceback(tmp_path):
    """Issue 25, item 9: ``fragmodel ... | head`` printed a BrokenPipeError traceback when the
    reader went away. The reader here closes its end before the command writes anything."""
    from fragmodel.geometry import example_fragment_path

    exe = str(Path(sys.executable).parent / "fragmodel")
    args = ["mass-props", str(example_fragment_path()), "--density", "7800", "--length-unit", "mm"]
    p = subprocess.Popen([exe, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    p.stdout.close()  # the reader is gone before the first write
    _, err = p.communicate(timeout=120)
    text = err.decode(errors="replace")
    assert "Traceback" not in text and "BrokenPipeError" not in text, text
