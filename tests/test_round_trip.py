"""`route --format csv|tsv | route --pairs -` gives the same routes for any name JSON can hold:
spaces at either end, U+2028, quotes, commas, tabs, a leading '#' (issue 21), by property."""

from __future__ import annotations

import csv
import io
import json
import re

import pytest
from helpers import invoke
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

NAMES = st.lists(st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=6), min_size=3, max_size=3, unique=True)
TRICKY = [" lead", "trail ", "a\u2028b", "\u2028", 'say "hi"', "x,y", "tab\there", "#hash", " ", "new\nline", "cr\r", "a>b\\"]


def _layout(folder, names) -> str:
    a, b, c = names
    path = folder / "names.yaml"
    text = json.dumps({"locations": names, "adjacency": {a: [b], b: [a, c], c: [b]}})  # JSON is YAML, but
    text = re.sub(r"\\ud[89ab][0-9a-f]{2}\\ud[c-f][0-9a-f]{2}", lambda m: json.loads(f'"{m.group()}"'), text)  # PyYAML wants astral raw
    path.write_text(text, encoding="utf-8")
    return str(path)


def _round_trip(folder, names, fmt):
    model = folder / f"{abs(hash(tuple(names)))}.npz"
    trained = invoke(["train", _layout(folder, names), "--model", model, "-q"])
    assert trained.exit_code == 0, trained.stderr
    pairs = "".join(json.dumps({"start": s, "goal": g}) + "\n" for s in names for g in names if s != g)
    first = invoke(["route", "--pairs", "-", "--format", fmt, "--model", model], input=pairs)
    assert first.exit_code == 0, first.stderr
    rows = list(csv.DictReader(io.StringIO(first.stdout, newline=""), delimiter="," if fmt == "csv" else "\t"))
    assert [(r["start"], r["goal"]) for r in rows] == [(s, g) for s in names for g in names if s != g]
    again = invoke(["route", "--pairs", "-", "--format", fmt, "--model", model], input=first.stdout)
    assert again.exit_code == 0, again.stderr
    assert again.stdout == first.stdout
    single = invoke(["route", "--format", fmt, "--model", model, "--", names[0], names[2]])  # "--": a name may start with "-"
    assert single.exit_code == 0, single.stderr
    back = invoke(["route", "--pairs", "-", "--format", "json", "--model", model], input=single.stdout)
    assert back.exit_code == 0, back.stderr
    assert json.loads(back.stdout)["route"] == [names[0], names[1], names[2]]


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(names=NAMES, fmt=st.sampled_from(["csv", "tsv"]))
def test_any_names_survive_csv_and_tsv(tmp_path, names, fmt):
    _round_trip(tmp_path, names, fmt)


def test_a_name_that_starts_with_a_dash_routes_after_double_dash_and_is_explained_without(tmp_path):
    _round_trip(tmp_path, ["0", "00", "-0"], "csv")  # found by hypothesis: "-0" read as an option
    model = next(tmp_path.glob("*.npz"))
    plain = invoke(["route", "0", "-0", "--model", model])
    assert plain.exit_code == 2
    assert plain.stderr == (
        "error: No such option: -0 (see 'root route --help'); a name that starts with '-' goes after '--', as in 'root route -- -0'\n"
    )
    assert invoke(["route", "--model", model, "--", "0", "-0"]).stdout == "0 → 00 → -0\n"


@pytest.mark.parametrize("fmt", ["csv", "tsv"])
def test_a_name_that_is_a_crlf_survives(tmp_path, fmt):
    _round_trip(tmp_path, ["0", "00", "\r\n"], fmt)  # found by hypothesis (the test helper had read "\r\n" as "\n")


def test_the_names_of_the_report_survive(tmp_path):
    for fmt in ("csv", "tsv"):
        for i in range(0, len(TRICKY), 3):
            _round_trip(tmp_path, TRICKY[i : i + 3], fmt)


def test_hand_written_csv_is_still_trimmed(run, trained_guitar):
    result = run(["route", "--pairs", "-", "--format", "json"], input="start, goal\n L9 , L1\n")
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["route"][0] == "L9"
