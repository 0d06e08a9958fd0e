"""Untrusted text (location names, strings from a model) never sends a control sequence to a
terminal: text and tables escape it, csv/tsv to a terminal escape it, machine formats elsewhere
keep the exact name (issue 21)."""

from __future__ import annotations

import csv
import io
import json
import os
import pty
import subprocess
import sys

import pytest
from helpers import ROOT

from qroute.output.formats import TableWriter

EVIL = "\x1b]0;owned\x07\x1b[2J"
SHOWN = "\\x1b]0;owned\\x07\\x1b[2J"
C1 = "c1\x9b31m\u202e"
C1_SHOWN = "c1\\x9b31m\\u202e"
RAW = ("\x1b", "\x07", "\x9b", "\u202e")

LAYOUT = {
    "name": "evil" + EVIL,
    "locations": [EVIL, "B", C1, "[/]", "far", "island"],
    "adjacency": {EVIL: ["B"], "B": [EVIL, C1, "[/]"], C1: ["B"], "[/]": ["B"], "far": ["island"]},
}


@pytest.fixture
def evil_model(run, tmp_path, model_path):
    layout = tmp_path / "evil.yaml"
    layout.write_text(json.dumps(LAYOUT), encoding="utf-8")
    result = run(["train", layout, "-q"])
    assert result.exit_code == 0, result.stderr
    return model_path


def _clean(result):
    assert "Traceback" not in result.stderr
    for ch in RAW:
        assert ch not in result.stdout and ch not in result.stderr, (ch, result.stdout, result.stderr)


def test_route_text_escapes_the_names(run, evil_model):
    result = run(["route", EVIL, C1])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == f"{SHOWN} → B → {C1_SHOWN}\n"
    _clean(result)


@pytest.mark.parametrize("fmt", ["csv", "tsv"])
def test_route_csv_and_tsv_off_a_terminal_keep_the_exact_names(run, evil_model, fmt):
    result = run(["route", EVIL, C1, "--format", fmt])
    assert result.exit_code == 0, result.stderr
    row = next(csv.DictReader(io.StringIO(result.stdout), delimiter="," if fmt == "csv" else "\t"))
    assert (row["start"], row["goal"]) == (EVIL, C1)


def test_json_keeps_the_exact_names_in_escapes(run, evil_model):
    result = run(["route", EVIL, C1, "--format", "json"])
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["route"] == [EVIL, "B", C1]
    assert "\\u009b" in result.stdout and "\\u202e" in result.stdout
    _clean(result)


@pytest.mark.parametrize(
    "args",
    [
        ["show-qtable", "--format", "table", "--goal", "B"],
        ["show-rewards", "--format", "table", "--goal", "B"],
        ["show-values", "--format", "table", "--goal", "B"],
        ["check"],
        ["info"],
    ],
)
def test_people_s_outputs_escape_every_model_string(run, evil_model, args):
    result = run(args)
    assert result.exit_code == 0, result.stderr
    _clean(result)
    if args[0] in ("show-qtable", "show-rewards", "show-values", "info"):
        assert SHOWN in result.stdout


def test_info_escapes_the_layout_name(run, evil_model):
    result = run(["info"])
    assert f"layout     evil{SHOWN} from " in result.stdout
    _clean(result)


def test_a_name_that_looks_like_markup_is_shown_as_it_is(run, evil_model):
    result = run(["show-values", "--format", "table", "--goal", "B"])
    assert result.exit_code == 0, result.stderr
    assert "[/]" in result.stdout


def test_an_error_naming_a_location_escapes_it(run, evil_model):
    result = run(["simulate", EVIL, "far", "--trips", "1"])
    assert result.exit_code == 1
    assert result.stderr == f"error: no route from {SHOWN} to far: far cannot be reached from {SHOWN} in this layout\n"


def test_values_table_escapes_trip_log_names(run):
    log = f'trip,location,reward\n1,"{EVIL}",1\n1,B,0\n'
    result = run(["values", "-", "--format", "table"], input=log)
    assert result.exit_code == 0, result.stderr
    assert SHOWN in result.stdout
    _clean(result)


def test_table_writer_escapes_for_a_terminal_only():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    screen, pipe = Terminal(), io.StringIO()
    for out in (screen, pipe):
        TableWriter(out, "csv", ("location", "value")).row([EVIL + ",x", 1.0])
    assert screen.getvalue() == f'location,value\n"{SHOWN},x",1\n'
    assert pipe.getvalue() == f'location,value\n"{EVIL},x",1\n'


def test_csv_to_a_real_terminal_is_escaped(evil_model):
    main, child = pty.openpty()
    try:
        done = subprocess.run(
            [sys.executable, "-m", "qroute", "route", EVIL, C1, "--format", "csv", "--model", str(evil_model)],
            stdout=child,
            stderr=subprocess.PIPE,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            timeout=120,
        )
        os.close(child)
        child = -1
        out = b""
        while True:
            try:
                chunk = os.read(main, 4096)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    finally:
        os.close(main)
        if child >= 0:
            os.close(child)
    assert done.returncode == 0, done.stderr
    text = out.decode().replace("\r\n", "\n")
    assert text.startswith(f"start,goal,via,hops,distance,route,error\n{SHOWN},{C1_SHOWN},,2,")
    assert not any(ch in text for ch in RAW)
