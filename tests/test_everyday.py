"""Everyday use (issue 8): help, conventions, pipes both ways; machine-readable output (issue 7 §5)."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys

import pytest
from helpers import GUITAR, ROOT, assert_clean_error

NAMES = ["A>1", "B,2", 'C"3', "D\t4", "E\r5", "F\n6", "G\\7", "H\u20288", "I\f9"]


@pytest.fixture
def odd_names(run, write_layout, tmp_path):
    """A chain of locations whose names hold every character that machine formats must protect."""
    locations = ", ".join(json.dumps(n) for n in NAMES)
    adjacency = "\n".join(f"  {json.dumps(a)}: [{json.dumps(b)}]" for a, b in zip(NAMES, NAMES[1:]))
    path = write_layout(f"name: odd\nlocations: [{locations}]\nadjacency:\n{adjacency}\n", name="odd.yaml")
    model = tmp_path / "odd.npz"
    result = run(["train", path, "--model", model])
    assert result.exit_code == 0, result.stderr
    return model


def _qroute(*args, input=None, env=None, cwd=None):
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "qroute", *map(str, args)], capture_output=True, text=True, input=input, env=full_env, cwd=cwd, timeout=120
    )


# ----------------------------------------------------------------------------------------------
# help and conventions


def test_short_help_and_version(run):
    long, short = run(["route", "--help"]), run(["route", "-h"])
    assert short.exit_code == 0 and short.stdout == long.stdout
    assert run(["-V"]).stdout == run(["--version"]).stdout
    assert run(["-V"]).stdout.startswith("qroute ")


@pytest.mark.parametrize("command", ["train", "route", "show-qtable", "show-rewards", "show-policy", "check", "simulate", "values"])
def test_every_command_help_ends_with_examples(run, command):
    text = run([command, "--help"]).stdout
    examples = text[text.index("Examples:") :].splitlines()[1:]
    assert examples and all(line.startswith("    qroute ") or line == "" for line in examples), examples
    assert "\x1b" not in text


def test_help_shows_defaults_choices_and_the_model_path(run, model_path):
    text = " ".join(run(["train", "--help"]).stdout.split())
    assert "--method <q-learning|sarsa|value-iteration>" in text
    assert "--rewards <auto|destination-bonus|living-penalty>" in text
    assert "--explore <epsilon|softmax>" in text
    assert "[default: q-learning]" in text and "[default: 0]" in text  # --method, --seed
    squeezed = "".join(text.split())  # click may break a long path anywhere
    assert "".join(f"[default: $QROUTE_MODEL, else $XDG_DATA_HOME/qroute/model.npz; here: {model_path}]".split()) in squeezed
    assert "--format <text|json|csv|tsv>" in " ".join(run(["route", "--help"]).stdout.split())


def test_choice_errors_read_the_same_for_every_choice_option(run, trained_guitar):
    for args, option in (
        (["train", GUITAR, "--method", "deep-q"], "--method"),
        (["train", GUITAR, "--rewards", "x"], "--rewards"),
        (["train", GUITAR, "--explore", "x"], "--explore"),
        (["route", "L9", "L1", "--format", "x"], "--format"),
    ):
        result = run(args)
        assert_clean_error(result, 2, startswith=f"Invalid value for '{option}': ")


def test_shell_completion_is_offered(run):
    assert "--install-completion" in run(["--help"]).stdout
    assert "--show-completion" in run(["--help"]).stdout


def test_location_names_complete_from_the_model(trained_guitar):
    env = {"_QROUTE_COMPLETE": "complete_bash", "COMP_WORDS": "qroute route L", "COMP_CWORD": "2", "QROUTE_MODEL": str(trained_guitar)}
    proc = _qroute(env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [f"L{i}" for i in range(1, 10)]


def test_closed_pipe_exits_zero_quietly(trained_guitar):
    proc = subprocess.run(
        f"'{sys.executable}' -m qroute show-qtable | head -1",
        shell=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "QROUTE_MODEL": str(trained_guitar)},
        executable="/bin/bash",
        timeout=120,
    )
    assert proc.stdout == "goal,from,to,q\n"
    assert proc.stderr == ""
    status = subprocess.run(
        f"'{sys.executable}' -m qroute show-qtable | head -1 >/dev/null; echo ${{PIPESTATUS[0]}}",
        shell=True,
        capture_output=True,
        text=True,
        executable="/bin/bash",
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT), "QROUTE_MODEL": str(trained_guitar)},
    )
    assert status.stdout.strip() == "0"


# ----------------------------------------------------------------------------------------------
# train: quiet, verbose, warnings, wording


def test_quiet_train_prints_nothing_and_saves(run, model_path):
    result = run(["train", GUITAR, "--quiet"])
    assert result.exit_code == 0 and result.stdout == "" and result.stderr == ""
    assert model_path.is_file()


def test_quiet_train_still_shows_errors(run, model_path):
    assert_clean_error(run(["train", GUITAR, "-q", "--alpha", "2"]), 2, "--alpha must be in (0, 1], got 2")


def test_verbose_train_shows_every_chunk(run):
    brief = run(["train", GUITAR, "--episodes", "240"]).stderr
    full = run(["train", GUITAR, "--episodes", "240", "-v"]).stderr
    chunks = [line for line in full.splitlines() if line.startswith("  episodes ")]
    assert len(chunks) == 12 and "  ..." not in full
    assert len([line for line in brief.splitlines() if line.startswith("  episodes ")]) == 6 and "  ..." in brief


def test_quiet_and_verbose_together_are_refused(run):
    assert_clean_error(run(["train", GUITAR, "-q", "-v"]), 2, "--quiet and --verbose do not go together")


def test_too_few_episodes_warns_but_succeeds(run):
    result = run(["train", GUITAR, "--episodes", "1"])
    assert result.exit_code == 0
    warning = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1
    assert warning[0].startswith("warning: only ")
    assert warning[0].endswith(
        "% of the trained pairs follow a shortest route after 1 episodes; train with more --episodes "
        "(or leave it out to size the training from the layout)"
    )


def test_enough_episodes_give_no_warning(run):
    assert "warning" not in run(["train", GUITAR, "--episodes", "400"]).stderr


def test_one_goal_is_singular(run):
    text = run(["train", GUITAR, "--goal", "L1"]).stderr
    assert "9 locations, 1 goal," in text
    assert "1 goals" not in text


# ----------------------------------------------------------------------------------------------
# simulate refuses what route refuses


def test_simulate_to_an_unreachable_goal_is_refused(run, write_layout, tmp_path):
    path = write_layout("locations: [A, B, C, D]\nadjacency:\n  A: [B]\n  C: [D]\n")
    assert run(["train", path]).exit_code == 0
    result = run(["simulate", "A", "C"])
    assert_clean_error(result, 1, "no route from A to C: C cannot be reached from A in this layout")
    assert run(["route", "A", "C"]).stderr == result.stderr


# ----------------------------------------------------------------------------------------------
# pipelines both ways


@pytest.mark.parametrize("fmt", ["csv", "tsv", "json"])
def test_pairs_read_what_route_writes(run, trained_guitar, fmt):
    pairs = "L9\tL1\nL1\tL6\nL4\tL3\n"
    first = run(["route", "--pairs", "-", "--format", fmt], input=pairs)
    assert first.exit_code == 0, first.stderr
    again = run(["route", "--pairs", "-", "--format", fmt], input=first.stdout)
    assert again.exit_code == 0, again.stderr
    assert again.stdout == first.stdout
    text = run(["route", "--pairs", "-"], input=first.stdout).stdout
    assert text == "L9 → L8 → L5 → L2 → L1\nL1 → L2 → L3 → L6\nL4 → L7 → L8 → L5 → L2 → L3\n"


def test_pairs_csv_via_column_is_used(run, trained_guitar):
    text = "start,goal,via\nL9,L1,L3\nL1,L6,\n"
    assert run(["route", "--pairs", "-"], input=text).stdout == "L9 → L8 → L5 → L2 → L3 → L2 → L1\nL1 → L2 → L3 → L6\n"


def test_pairs_via_option_applies_to_pairs_without_their_own(run, trained_guitar):
    text = "start,goal,via\nL9,L1,\nL1,L6,L5\n"
    result = run(["route", "--pairs", "-", "--via", "L3"], input=text)
    assert result.stdout == "L9 → L8 → L5 → L2 → L3 → L2 → L1\nL1 → L2 → L5 → L2 → L3 → L6\n"


def test_pairs_format_can_be_forced(run, trained_guitar):
    # A header-less CSV file would be read as START<TAB>GOAL lines; --pairs-format says otherwise.
    result = run(["route", "--pairs", "-", "--pairs-format", "csv"], input="L9,L1\n")
    assert_clean_error(result, 2, "stdin:1: the header must name 'start' and 'goal' columns; it lacks 'start', 'goal'")


@pytest.mark.parametrize(
    "text, message",
    [
        ("start,goal\nL9,L1,L3\n", "stdin:2: expected 2 fields as in the header, got 3"),
        ("start,goal\nL9,L10\n", "stdin:2: unknown location 'L10' in layout 'guitar-factory'; did you mean L1?"),
        ('{"start": "L9"}\n', "stdin:1: 'start' and 'goal' must be location names (strings)"),
        ('{"start": "L9", "goal": "L1", "via": "L3"}\n', "stdin:1: 'via' must be a list of location names"),
        ('{"start": "L9", "goal": "L1"}\n{oops\n', "stdin:2: not a JSON object: '{oops'"),
        ('start,goal\n"L9,L1\n', "stdin:2: not valid CSV: unexpected end of data"),
    ],
)
def test_malformed_pairs_name_their_line(run, trained_guitar, text, message):
    assert_clean_error(run(["route", "--pairs", "-"], input=text), 2, message)


def test_pairs_lines_split_on_newline_only(run, trained_guitar):
    # \f, \x85 and U+2028 are not line ends: the line number of the mistake is the editor's.
    result = run(["route", "--pairs", "-"], input="L9\tL1\nL1\f\tL6\u2028\nL9\tL10\n")
    assert_clean_error(result, 2, startswith="stdin:3: unknown location 'L10'")


def test_odd_names_survive_csv_tsv_and_json(run, odd_names):
    start, goal = NAMES[0], NAMES[-1]
    for fmt, delimiter in (("csv", ","), ("tsv", "\t")):
        result = run(["route", start, goal, "--format", fmt, "--model", odd_names])
        assert result.exit_code == 0, result.stderr
        rows = list(csv.reader(io.StringIO(result.stdout, newline=""), delimiter=delimiter))
        assert len(rows) == 2
        record = dict(zip(rows[0], rows[1]))
        assert (record["start"], record["goal"]) == (start, goal)
        from qroute.routing.pairs import split_stops

        assert split_stops(record["route"]) == NAMES
        again = run(["route", "--pairs", "-", "--format", "json", "--model", odd_names], input=result.stdout)
        assert again.exit_code == 0, again.stderr
        assert json.loads(again.stdout)["route"] == NAMES
    as_json = json.loads(run(["route", start, goal, "--format", "json", "--model", odd_names]).stdout)
    assert as_json["route"] == NAMES


def test_odd_names_survive_show_qtable_and_show_policy_csv(run, odd_names):
    for command, columns in ((["show-qtable", "--goal", NAMES[0]], 4), (["show-policy", "--goal", NAMES[0]], 2)):
        out = run([*command, "--format", "csv", "--model", odd_names]).stdout
        rows = list(csv.reader(io.StringIO(out, newline="")))
        assert all(len(r) == columns for r in rows)
        names = {r[1] for r in rows[1:]} if columns == 4 else {r[0] for r in rows[1:]}
        assert names == set(NAMES)


def test_simulate_log_to_values_works_for_any_name(run, odd_names):
    log = run(["simulate", NAMES[0], NAMES[-1], "--trips", "3", "--log", "-", "--model", odd_names])
    assert log.exit_code == 0, log.stderr
    values = run(["values", "-", "--format", "json"], input=log.stdout)
    assert values.exit_code == 0, values.stderr
    rows = [json.loads(line) for line in values.stdout.split("\n") if line]  # not splitlines: U+2028 is in a name
    assert [r["location"] for r in rows] == NAMES[:-1]
    # living-penalty? no: the odd chain trains with the seed's destination-bonus, 1 per move
    assert [r["value"] for r in rows] == [8 - i for i in range(8)]


def test_values_reads_fields_of_any_length(run):
    name = "x" * 200_000
    result = run(["values", "-", "--format", "csv"], input=f"trip,location,reward\n1,{name},3\n")
    assert result.exit_code == 0, result.stderr[:300]
    assert result.stdout == f"location,value\n{name},3\n"


def test_values_json_never_writes_nan_or_infinity(run):
    log = "trip,location,reward\n1,A,1e308\n1,B,1e308\n"
    result = run(["values", "-", "--format", "json"], input=log)
    assert result.exit_code == 0
    assert result.stdout == '{"location": "A", "value": null}\n{"location": "B", "value": 1e+308}\n'
    assert (
        result.stderr == "warning: the returns of 1 locations (first: 'A') overflow a float64; they are written as empty (null in JSON)\n"
    )


def test_values_error_quotes_a_long_line_shortly(run):
    result = run(["values", "-"], input="trip,location,reward\n1,A," + "z" * 100_000 + "\n")
    assert result.exit_code == 2
    assert len(result.stderr) < 200
    assert result.stderr.startswith("error: stdin:2: reward 'zzzz")


def test_ascii_stdout_escapes_what_it_cannot_show(run, write_layout, tmp_path):
    path = write_layout("locations: [Café, Bühne]\nadjacency:\n  Café: [Bühne]\n")
    model = tmp_path / "m.npz"
    assert _qroute("train", path, "--model", model).returncode == 0
    proc = _qroute("route", "Café", "Bühne", "--model", model, env={"PYTHONIOENCODING": "ascii"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "Caf\\xe9 -> B\\xfchne\n"


def test_no_runtime_warning_reaches_stderr(write_layout, tmp_path):
    path = write_layout("locations: [A, B, C]\nadjacency:\n  A: [B]\n")
    proc = _qroute("train", path, "--model", tmp_path / "m.npz", cwd=tmp_path)
    assert proc.returncode == 0
    assert "RuntimeWarning" not in proc.stderr


# ----------------------------------------------------------------------------------------------
# knowing which model you have


SMALL = ROOT / "layouts" / "small-warehouse.yaml"


def test_info_text_says_what_the_model_is(run, model_path):
    assert run(["train", SMALL, "--goal", "Packing", "--goal", "r0c0", "--seed", "3"]).exit_code == 0
    result = run(["info"])
    assert result.exit_code == 0 and result.stderr == ""
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == [
        "model",
        "layout",
        "locations",
        "goals",
        "trained",
        "rewards",
        "slip",
        "options",
        "routes",
    ]
    size = model_path.stat().st_size
    assert lines[0] == f"model      {model_path} ({size / 1e3:.1f} kB, format 2, written by qroute 0.2.0)"
    assert lines[1].startswith(f"layout     small-warehouse from {SMALL}, sha256 ")
    assert lines[2] == "locations  48 (90 moves, stations Charger, Dock, Packing)"
    assert lines[3] == "goals      2: Packing, r0c0"
    assert "seed 3" in lines[7]
    assert lines[8] == "routes     100.0% shortest (hops): 94 of 94 trained pairs, when trained"  # 2 goals x 47 starts


def test_info_json_lists_every_goal_stations_first(run):
    assert run(["train", SMALL]).exit_code == 0
    info = json.loads(run(["info", "--format", "json"]).stdout)
    assert info["goal_count"] == 48 and len(info["goals"]) == 48
    assert info["goals"][:3] == ["Packing", "Dock", "Charger"]  # the stations, in the order trained
    assert info["all_locations_are_goals"] is True
    assert info["rewards"]["scheme"] == "destination-bonus" and info["slip"] == 0
    assert info["check"] == {
        "pairs": 2256,
        "optimal": 2256,
        "unreachable": 0,
        "measure": "hops",
        "yardstick": "shortest",
        "never_arrive": 0,
    }
    assert info["layout_hash"] == __import__("qroute.layouts.layout", fromlist=["load_layout"]).load_layout(SMALL).content_hash


def test_info_without_a_model(run, model_path):
    assert_clean_error(run(["info"]), 2, f"{model_path}: no model there; train one first with 'qroute train LAYOUT'")


def test_replacing_a_model_of_another_layout_says_so(run, model_path):
    assert run(["train", GUITAR, "-q"]).exit_code == 0
    result = run(["train", SMALL, "-q"])
    assert result.exit_code == 0
    assert result.stderr == (
        f"warning: the model replaced at {model_path} was trained on another layout, 'guitar-factory' ('{GUITAR}'); its routes are gone\n"
    )
    assert run(["train", SMALL, "-q", "--seed", "1"]).stderr == ""  # the same layout again: nothing to say


def test_untrained_station_goal_advice_keeps_the_trained_goals(run):
    assert run(["train", SMALL, "--goal", "Dock", "--goal", "Packing"]).exit_code == 0
    result = run(["route", "Charger", "r0c3"])
    assert_clean_error(
        result,
        1,
        "the model was not trained for goal 'r0c3' (trained: Dock, Packing); to keep those and add it: "
        f"qroute train {SMALL} --goal Dock --goal Packing --goal r0c3",
    )
    assert run(["route", "r0c0", "Charger"]).stderr.endswith("--goal Dock --goal Packing --goal Charger\n")


def test_route_map_shows_the_hazards_it_avoids(run, model_path):
    assert run(["train", ROOT / "layouts" / "cliff-walking.yaml", "-q"]).exit_code == 0
    lines = run(["route", "Start", "Goal", "--map"]).stdout.splitlines()
    assert lines[3] == "SXXXXXXXXXXG"  # the cliff between start and goal
    assert lines[2] == "→" * 11 + "↓"
