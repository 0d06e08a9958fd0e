"""Any stream encoding and error handler gives output or a one-line error, never a traceback
(issue 21): names that stdout cannot encode are printed with backslash escapes."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from helpers import ROOT

LAYOUT = """
locations: [café, B, "Dock é"]
adjacency:
  café: [B]
  B: [café, "Dock é"]
  "Dock é": [B]
"""

ENVIRONMENTS = {
    "ascii:surrogateescape": {"PYTHONIOENCODING": "ascii:surrogateescape"},
    "C locale": {"LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONIOENCODING": ""},
    "latin-1:surrogatepass": {"PYTHONIOENCODING": "ascii:surrogatepass"},
    "ascii:strict": {"PYTHONIOENCODING": "ascii:strict"},
}


def _qroute(*args, env, input=None):
    full = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    full = {k: v for k, v in full.items() if v != ""}
    return subprocess.run([sys.executable, "-m", "qroute", *map(str, args)], capture_output=True, input=input, env=full, timeout=120)


@pytest.fixture(scope="module")
def accented(tmp_path_factory):
    folder = tmp_path_factory.mktemp("accented")
    layout = folder / "accented.yaml"
    layout.write_text(LAYOUT.lstrip(), encoding="utf-8")
    model = folder / "model.npz"
    done = _qroute("train", layout, "--model", model, "-q", env={})
    assert done.returncode == 0, done.stderr
    return model


COMMANDS = {
    "route": (["route", "--pairs", "-"], b"B\tcaf\xc3\xa9\n", b"B -> caf\\xe9\n"),
    "show-policy": (["show-policy", "--goal", "B"], None, b"location,next\ncaf\\xe9,B\nB,\nDock \\xe9,B\n"),
    "show-values": (["show-values", "--goal", "B", "--format", "csv"], None, None),
    "show-qtable": (["show-qtable", "--format", "tsv"], None, None),
    "values": (["values", "-"], b"trip,location,reward\n1,caf\xc3\xa9,1\n1,B,0\n", b"location,value\ncaf\\xe9,1\nB,0\n"),
}


@pytest.mark.parametrize("environment", list(ENVIRONMENTS))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_names_stdout_cannot_encode_are_escaped(accented, command, environment):
    args, stdin, expected = COMMANDS[command]
    done = (
        _qroute(*args, "--model", accented, env=ENVIRONMENTS[environment], input=stdin)
        if command != "values"
        else _qroute(*args, env=ENVIRONMENTS[environment], input=stdin)
    )
    assert b"Traceback" not in done.stderr, done.stderr.decode(errors="replace")
    assert done.returncode == 0, done.stderr
    assert done.stderr == b""
    assert b"caf\\xe9" in done.stdout
    done.stdout.decode("ascii")  # nothing left that is not ASCII
    if expected is not None:
        assert done.stdout == expected


@pytest.mark.parametrize("environment", ["ascii:surrogateescape", "C locale"])
def test_an_error_naming_an_accented_location_is_one_line(accented, environment):
    done = _qroute("route", "--pairs", "-", "--model", accented, env=ENVIRONMENTS[environment], input=b"B\tcaf\xc3\xa9s\n")
    assert done.returncode == 2
    assert done.stdout == b""
    assert done.stderr.count(b"\n") == 1 and done.stderr.startswith(b"error: stdin:1: ") and b"Traceback" not in done.stderr
