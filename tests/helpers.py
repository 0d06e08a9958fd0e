"""Helpers the tests share: where the repository's files are, running the CLI in-process, and the
assertions about what a user sees. (Fixtures are in ``conftest.py``.)"""

from __future__ import annotations

import csv
import io
import traceback
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest
from typer.testing import CliRunner

from qroute.cli import app

ROOT = Path(__file__).resolve().parent.parent
LAYOUTS = ROOT / "layouts"
GUITAR = LAYOUTS / "guitar.yaml"


@dataclass
class RunResult:
    exit_code: int
    stdout: str
    stderr: str
    exception: BaseException | None

    @property
    def output(self) -> str:
        return self.stdout + self.stderr


def invoke(args: list[str] | str, input: str | None = None) -> RunResult:
    """Run ``qroute ARGS`` in-process with typer's CliRunner (stdout and stderr kept apart).

    An exception that escapes the CLI (anything but SystemExit) is what a user would see as a
    Python traceback on stderr with exit code 1: it is appended to ``stderr`` that way, so the
    tests' "no traceback" checks catch crashes.
    """
    if isinstance(args, str):
        args = args.split()
    runner = CliRunner()
    result = runner.invoke(app, [str(a) for a in args], input=input)
    # the bytes as a pipe gets them: click's Result.stdout/.stderr turn "\r\n" into "\n" (a name may hold "\r\n")
    stdout = result.stdout_bytes.decode("utf-8", "replace")
    stderr = (result.stderr_bytes or b"").decode("utf-8", "replace")
    exc = result.exception
    if exc is not None and not isinstance(exc, SystemExit):
        stderr += "".join(traceback.format_exception(exc))  # starts with "Traceback (most recent call last):"
    return RunResult(result.exit_code, stdout, stderr, exc)


# Assertions shared by the CLI tests


def assert_clean_error(result, exit_code: int, message: str | None = None, startswith: str | None = None):
    """An error as the CLI promises it: exit code, nothing on stdout, one 'error:' line on stderr."""
    assert result.exit_code == exit_code, (result.exit_code, result.stderr)
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert "\x1b" not in result.stderr
    if message is not None:
        assert result.stderr == f"error: {message}\n"
    if startswith is not None:
        assert result.stderr.startswith(f"error: {startswith}")
        assert result.stderr.endswith("\n") and result.stderr.count("\n") == 1


def assert_routes_are_shortest(run, model, graph: nx.DiGraph, goals: list[str]) -> int:
    """Ask `qroute route --pairs` for every (start, goal) pair networkx can connect; every route must
    be a walk along the graph's moves with the breadth-first hop count. Returns the pair count."""
    reverse = graph.reverse(copy=True)
    pairs, expected = [], []
    for goal in goals:
        for start, hops in sorted(nx.single_source_shortest_path_length(reverse, goal).items()):
            if start != goal:
                pairs.append((start, goal))
                expected.append(hops)
    text = "".join(f"{start}\t{goal}\n" for start, goal in pairs)
    result = run(["route", "--pairs", "-", "--format", "csv", "--model", model], input=text)
    assert result.exit_code == 0, result.stderr[-2000:]
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert len(rows) == len(pairs)
    wrong = []
    for (start, goal), hops, row in zip(pairs, expected, rows):
        stops = row["route"].split(">")
        ok = (
            (row["start"], row["goal"]) == (start, goal)
            and stops[0] == start
            and stops[-1] == goal
            and all(graph.has_edge(a, b) for a, b in zip(stops, stops[1:]))
            and len(stops) - 1 == hops
            and row["hops"] == str(hops)
        )
        if not ok:
            wrong.append((start, goal, hops, row["route"]))
    assert not wrong, f"{len(wrong)} of {len(pairs)} routes are not shortest walks, e.g. {wrong[:3]}"
    return len(pairs)


def assert_layout_refused(run, path, expected: str, model_path: Path) -> None:
    """A broken layout: the loader's exact message, the same one-line CLI error, no model written."""
    from qroute.errors import LayoutError
    from qroute.layouts.layout import load_layout

    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == expected
    assert_clean_error(run(["train", path]), 2, expected)
    assert not model_path.exists()
