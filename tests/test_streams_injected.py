"""Commands take their standard streams from the object passed in (``CliRunner.invoke(..., obj=Streams(...))``),
so a test can say "stdout is a terminal" without a pseudo-terminal."""

from __future__ import annotations

import io

from helpers import GUITAR
from typer.testing import CliRunner

from qroute.cli import app
from qroute.output.terminal import Streams


def run_with(streams: Streams, args: list[str]) -> int:
    return CliRunner().invoke(app, [str(a) for a in args], obj=streams).exit_code


def test_a_terminal_stdout_gets_the_table_and_a_pipe_gets_csv(model_path):
    assert run_with(Streams(io.StringIO(), io.StringIO(), False, False, True), ["train", GUITAR, "-q"]) == 0
    terminal = Streams(io.StringIO(), io.StringIO(), True, False, True)
    assert run_with(terminal, ["show-values", "--goal", "L1"]) == 0
    table = terminal.out.getvalue()
    lines = table.splitlines()
    assert lines[0].split() == ["values", "for", "goal", "L1"]  # a rich table's title, then its box
    assert lines[1].startswith("┏") and "location" in lines[2]
    assert "," not in table  # a table for people, not csv
    pipe = Streams(io.StringIO(), io.StringIO(), False, False, True)
    assert run_with(pipe, ["show-values", "--goal", "L1"]) == 0
    assert pipe.out.getvalue().splitlines()[0] == "location,value"


def test_the_route_goes_to_the_streams_passed_in(model_path):
    assert run_with(Streams(io.StringIO(), io.StringIO(), False, False, True), ["train", GUITAR, "-q"]) == 0
    given = Streams(io.StringIO(), io.StringIO(), False, False, True)
    assert run_with(given, ["route", "L9", "L1"]) == 0
    assert given.out.getvalue() == "L9 → L8 → L5 → L2 → L1\n"
