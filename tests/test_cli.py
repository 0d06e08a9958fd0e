"""CLI sessions: exact stdout, stderr and exit codes, as a user at a shell would see them (the show
commands: test_cli_show.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from helpers import GUITAR, ROOT, assert_clean_error

from qroute.layouts.layout import load_layout

ISLANDS = """
    name: islands
    locations: [A, B, C, D]
    adjacency:
      A: [B]
      C: [D]
"""


@pytest.fixture
def islands(run, write_layout, tmp_path):
    path = write_layout(ISLANDS, name="islands.yaml")
    model = tmp_path / "islands.npz"
    result = run(["train", path, "--model", model])
    assert result.exit_code == 0, result.stderr
    return model


# ----------------------------------------------------------------------------------------------
# train


def test_train_summary_goes_to_stderr(run, model_path):
    result = run(["train", GUITAR])
    assert result.exit_code == 0
    assert result.stdout == ""
    assert result.stderr.startswith(
        "training 'guitar-factory': 9 locations, 9 goals, q-learning, destination-bonus rewards, alpha 0.9, gamma 0.75"
    )
    assert "shortest routes: 72 of 72 trained pairs (100.0%) follow a shortest route (hops)" in result.stderr
    assert result.stderr.endswith(f"model saved to {model_path}\n")
    assert "\x1b" not in result.stderr
    assert model_path.is_file()


def test_train_with_fixed_episodes_reports_them(run):
    result = run(["train", GUITAR, "--episodes", "80"])
    assert result.exit_code == 0
    assert ", 80 episodes" in result.stderr.splitlines()[0]
    assert "trained 80 episodes (budget used)" in result.stderr
    assert "72 of 72 trained pairs" in result.stderr


def test_train_islands_reports_pairs_without_route(run, write_layout, tmp_path):
    path = write_layout(ISLANDS, name="islands.yaml")
    result = run(["train", path, "--model", tmp_path / "i.npz"])
    assert result.exit_code == 0
    assert result.stdout == ""
    assert "shortest routes: 4 of 4 trained pairs (100.0%) follow a shortest route (hops); 8 pairs have no route at all" in result.stderr


def test_train_islands_prints_no_python_warning(write_layout, tmp_path):
    path = write_layout(ISLANDS, name="islands.yaml")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["QROUTE_MODEL"] = str(tmp_path / "sub.npz")
    proc = subprocess.run(
        [sys.executable, "-m", "qroute", "train", str(path)], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert "8 pairs have no route at all" in proc.stderr
    assert "Warning" not in proc.stderr
    assert "optimality.py" not in proc.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["--alpha", "0"], "--alpha must be in (0, 1], got 0"),
        (["--alpha", "1.5"], "--alpha must be in (0, 1], got 1.5"),
        (["--gamma", "-0.1"], "--gamma must be in [0, 1], got -0.1"),
        (["--gamma", "1.1"], "--gamma must be in [0, 1], got 1.1"),
        (["--episodes", "0"], "--episodes must be at least 1, got 0"),
        (["--epsilon", "1.5"], "--epsilon must be in [0, 1], got 1.5"),
        (["--goal", "L99"], "unknown location 'L99' in layout 'guitar-factory'; did you mean L9?"),
        (
            ["--gamma", "1", "--rewards", "destination-bonus"],
            "gamma = 1 makes destination-bonus values infinite (staying at the destination pays forever); "
            "use gamma below 1 or --rewards living-penalty",
        ),
    ],
)
def test_train_bad_option_is_a_clean_error(run, model_path, args, message):
    result = run(["train", GUITAR, *args])
    assert_clean_error(result, 2, message)
    assert not model_path.exists()


def test_train_unknown_reward_scheme_is_a_clean_error(run, model_path):
    result = run(["train", GUITAR, "--rewards", "bogus"])
    assert_clean_error(result, 2, startswith="")
    assert "bogus" in result.stderr


def test_show_rewards_unknown_reward_scheme_is_a_clean_error(run):
    result = run(["show-rewards", "--layout", GUITAR, "--rewards", "bogus", "--format", "csv"])
    assert_clean_error(result, 2, startswith="")


def test_train_broken_layout_is_a_clean_error(run, write_layout, model_path):
    path = write_layout("""
        locations: [L1, L2]
        adjacency:
          L1: [L2]
        priorities:
          L1: high
    """)
    result = run(["train", path])
    assert_clean_error(result, 2, f"{path}:5: the priority of 'L1' must be a number, got 'high'")
    assert not model_path.exists()


def test_train_missing_layout_file(run, tmp_path):
    path = tmp_path / "nope.yaml"
    assert_clean_error(run(["train", path]), 2, f"{path}: no such layout file")


def test_train_layout_without_any_move_is_refused(run, write_layout, tmp_path):
    """Nothing to learn: refused (issue 8), where it used to train a model of no moves."""
    path = write_layout("""
        locations: [A, B]
    """)
    result = run(["train", path, "--model", tmp_path / "empty.npz"])
    assert_clean_error(
        result, 2, f"{path}: no location has a move to another ('adjacency' and 'one_way' list none): there is nothing to learn"
    )
    assert not (tmp_path / "empty.npz").exists()


def test_train_layout_with_an_isolated_location(run, write_layout, tmp_path):
    path = write_layout("""
        locations: [A, B, LONELY]
        adjacency:
          A: [B]
    """)
    model = tmp_path / "lonely.npz"
    result = run(["train", path, "--model", model])
    assert result.exit_code == 0, result.stderr
    assert "4 pairs have no route at all" in result.stderr
    assert_clean_error(
        run(["route", "LONELY", "A", "--model", model]), 1, "no route from LONELY to A: A cannot be reached from LONELY in this layout"
    )
    assert_clean_error(
        run(["route", "A", "LONELY", "--model", model]), 1, "no route from A to LONELY: LONELY cannot be reached from A in this layout"
    )
    assert run(["route", "LONELY", "LONELY", "--model", model]).stdout == "LONELY\n"


# ----------------------------------------------------------------------------------------------
# route


def test_route_l9_to_l1(run, trained_guitar):
    result = run(["route", "L9", "L1"])
    assert result.exit_code == 0
    assert result.stdout == "L9 → L8 → L5 → L2 → L1\n"
    assert result.stderr == ""


def test_route_default_goal_is_top_priority(run, trained_guitar):
    result = run(["route", "L9"])
    assert result.exit_code == 0
    assert result.stdout == "L9 → L8 → L5 → L2 → L3 → L6\n"


def test_route_default_goal_without_priorities_is_an_error(run, write_layout):
    path = write_layout("""
        name: plain
        locations: [A, B]
        adjacency:
          A: [B]
    """)
    assert run(["train", path]).exit_code == 0
    assert_clean_error(run(["route", "A"]), 2, "missing GOAL: layout 'plain' sets no priorities, so there is no default destination")


def test_route_via_joins_legs_without_repeating_the_stop(run, trained_guitar):
    result = run(["route", "L9", "L1", "--via", "L3"])
    assert result.exit_code == 0
    assert result.stdout == "L9 → L8 → L5 → L2 → L3 → L2 → L1\n"
    assert result.stdout.count("L3") == 1


def test_route_several_vias_in_order(run, trained_guitar):
    result = run(["route", "L1", "L9", "--via", "L3", "--via", "L4", "--format", "json"])
    assert result.exit_code == 0
    assert json.loads(result.stdout) == {
        "start": "L1",
        "goal": "L9",
        "via": ["L3", "L4"],
        "route": ["L1", "L2", "L3", "L2", "L5", "L8", "L7", "L4", "L7", "L8", "L9"],
        "hops": 10,
        "distance": 10,
    }


@pytest.mark.parametrize("via", ["L9", "L1"])
def test_route_via_start_or_goal_adds_nothing(run, trained_guitar, via):
    result = run(["route", "L9", "L1", "--via", via])
    assert result.exit_code == 0
    assert result.stdout == "L9 → L8 → L5 → L2 → L1\n"


def test_route_start_equals_goal_is_one_stop(run, trained_guitar):
    result = run(["route", "L5", "L5"])
    assert result.exit_code == 0
    assert result.stdout == "L5\n"
    result = run(["route", "L5", "L5", "--format", "json"])
    assert json.loads(result.stdout) == {"start": "L5", "goal": "L5", "via": [], "route": ["L5"], "hops": 0, "distance": 0}


def test_route_json(run, trained_guitar):
    result = run(["route", "L9", "L1", "--format", "json"])
    assert result.exit_code == 0
    assert result.stdout.endswith("\n") and result.stdout.count("\n") == 1
    assert json.loads(result.stdout) == {
        "start": "L9",
        "goal": "L1",
        "via": [],
        "route": ["L9", "L8", "L5", "L2", "L1"],
        "hops": 4,
        "distance": 4,
    }


def test_route_csv(run, trained_guitar):
    result = run(["route", "L9", "L1", "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == "start,goal,via,hops,distance,route,error\nL9,L1,,4,4,L9>L8>L5>L2>L1,\n"


def test_route_tsv(run, trained_guitar):
    result = run(["route", "L9", "L6", "--format", "tsv"])
    assert result.exit_code == 0
    assert result.stdout == "start\tgoal\tvia\thops\tdistance\troute\terror\nL9\tL6\t\t5\t5\tL9>L8>L5>L2>L3>L6\t\n"


def test_route_unknown_location(run, trained_guitar):
    result = run(["route", "L99", "L1"])
    assert_clean_error(result, 2, "unknown location 'L99' in layout 'guitar-factory'; did you mean L9?")


def test_route_unknown_goal_and_via(run, trained_guitar):
    assert_clean_error(run(["route", "L9", "L99"]), 2, "unknown location 'L99' in layout 'guitar-factory'; did you mean L9?")
    assert_clean_error(run(["route", "L9", "L1", "--via", "L99"]), 2, "unknown location 'L99' in layout 'guitar-factory'; did you mean L9?")


def test_route_unknown_location_without_close_match_lists_known(run, trained_guitar):
    assert_clean_error(
        run(["route", "ZZZ", "L1"]),
        2,
        "unknown location 'ZZZ' in layout 'guitar-factory'; known locations: L1, L2, L3, L4, L5, L6, L7, L8, L9",
    )


def test_route_unreachable_goal(run, islands):
    result = run(["route", "A", "C", "--model", islands])
    assert_clean_error(result, 1, "no route from A to C: C cannot be reached from A in this layout")
    ok = run(["route", "A", "B", "--model", islands])
    assert ok.exit_code == 0 and ok.stdout == "A → B\n"


def test_route_without_model_tells_to_train(run, model_path):
    result = run(["route", "L9", "L1"])
    assert_clean_error(result, 2, f"{model_path}: no model there; train one first with 'qroute train LAYOUT'")


def test_route_for_untrained_goal(run):
    assert run(["train", GUITAR, "--goal", "L1"]).exit_code == 0
    assert run(["route", "L9", "L1"]).stdout == "L9 → L8 → L5 → L2 → L1\n"
    # issue 8: the advice keeps the trained goals (following "--goal L6" alone would drop L1)
    assert_clean_error(
        run(["route", "L9", "L6"]),
        1,
        f"the model was not trained for goal 'L6' (trained: L1); to keep those and add it: qroute train {GUITAR} --goal L1 --goal L6",
    )


def test_route_missing_start(run, trained_guitar):
    assert_clean_error(run(["route"]), 2, "missing START: say where the robot starts (or give --pairs FILE)")


def test_route_bad_format_is_a_usage_error(run, trained_guitar):
    result = run(["route", "L9", "L1", "--format", "xml"])
    assert_clean_error(result, 2, startswith="")
    assert "xml" in result.stderr
    assert "--format" in result.stderr


def test_route_map_on_a_list_layout(run, trained_guitar):
    assert_clean_error(run(["route", "L9", "L1", "--map"]), 2, "--map draws grid layouts only; this layout is a list of locations")


# ----------------------------------------------------------------------------------------------
# route --pairs


PAIRS = "L9\tL1\nL1 L6\n\n# a comment\n  L5   L5  \nL3\tL7\nL4 L6\n"
PAIR_ROUTES = [
    ("L9", "L1", ["L9", "L8", "L5", "L2", "L1"]),
    ("L1", "L6", ["L1", "L2", "L3", "L6"]),
    ("L5", "L5", ["L5"]),
    ("L3", "L7", ["L3", "L2", "L5", "L8", "L7"]),
    ("L4", "L6", ["L4", "L7", "L8", "L5", "L2", "L3", "L6"]),
]


def test_pairs_text_in_input_order(run, trained_guitar):
    result = run(["route", "--pairs", "-"], input=PAIRS)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == "".join(" → ".join(r) + "\n" for _, _, r in PAIR_ROUTES)
    assert result.stderr == ""


def test_pairs_json_lines_in_input_order(run, trained_guitar):
    result = run(["route", "--pairs", "-", "--format", "json"], input=PAIRS)
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == len(PAIR_ROUTES)
    assert [json.loads(line) for line in lines] == [
        {"start": s, "goal": g, "via": [], "route": r, "hops": len(r) - 1, "distance": len(r) - 1} for s, g, r in PAIR_ROUTES
    ]


def test_pairs_csv_with_header_in_input_order(run, trained_guitar):
    result = run(["route", "--pairs", "-", "--format", "csv"], input=PAIRS)
    assert result.exit_code == 0, result.stderr
    expected = "start,goal,via,hops,distance,route,error\n" + "".join(
        f"{s},{g},,{len(r) - 1},{len(r) - 1},{'>'.join(r)},\n" for s, g, r in PAIR_ROUTES
    )
    assert result.stdout == expected


def test_pairs_from_a_file(run, trained_guitar, tmp_path):
    pairs = tmp_path / "pairs.tsv"
    pairs.write_text("L9\tL1\r\nL1\tL6\r\n", encoding="utf-8")
    result = run(["route", "--pairs", pairs])
    assert result.exit_code == 0
    assert result.stdout == "L9 → L8 → L5 → L2 → L1\nL1 → L2 → L3 → L6\n"


def test_pairs_with_via(run, trained_guitar):
    result = run(["route", "--pairs", "-", "--via", "L3", "--format", "csv"], input="L9 L1\nL1 L6\n")
    assert result.exit_code == 0
    assert result.stdout == ("start,goal,via,hops,distance,route,error\nL9,L1,L3,6,6,L9>L8>L5>L2>L3>L2>L1,\nL1,L6,L3,3,3,L1>L2>L3>L6,\n")


def test_pairs_empty_input_gives_only_the_header(run, trained_guitar):
    result = run(["route", "--pairs", "-", "--format", "csv"], input="")
    assert result.exit_code == 0
    assert result.stdout == "start,goal,via,hops,distance,route,error\n"


def test_pairs_malformed_line_names_its_number(run, trained_guitar):
    result = run(["route", "--pairs", "-"], input="L9\tL1\nL1 L6 L3\nL2 L3\n")
    assert_clean_error(result, 2, "stdin:2: expected 'START<TAB>GOAL', got 'L1 L6 L3'")


def test_pairs_single_field_line(run, trained_guitar):
    result = run(["route", "--pairs", "-", "--format", "json"], input="L9 L1\n\nL4\n")
    assert_clean_error(result, 2, "stdin:3: expected 'START<TAB>GOAL', got 'L4'")


def test_pairs_unknown_location_names_its_line(run, trained_guitar, tmp_path):
    pairs = tmp_path / "pairs.txt"
    pairs.write_text("L9\tL1\nL1\tL6\nL99\tL1\n", encoding="utf-8")
    result = run(["route", "--pairs", pairs])
    assert_clean_error(result, 2, f"{pairs}:3: unknown location 'L99' in layout 'guitar-factory'; did you mean L9?")


def test_pairs_missing_file(run, trained_guitar, tmp_path):
    assert_clean_error(run(["route", "--pairs", tmp_path / "no.txt"]), 2, f"{tmp_path / 'no.txt'}: no such file")


def test_pairs_and_start_together_is_an_error(run, trained_guitar):
    assert_clean_error(run(["route", "L9", "--pairs", "-"], input="L9 L1\n"), 2, "give either START [GOAL] or --pairs FILE, not both")


def test_pairs_unreachable_pair_fails_with_exit_1_and_keeps_the_others(run, islands):
    result = run(["route", "--pairs", "-", "--model", islands, "--format", "csv"], input="A\tB\nA\tC\nB A\n")
    assert result.exit_code == 1
    assert result.stdout == (
        "start,goal,via,hops,distance,route,error\n"
        "A,B,,1,1,A>B,\n"
        "A,C,,,,,no route from A to C: C cannot be reached from A in this layout\n"
        "B,A,,1,1,B>A,\n"
    )
    assert result.stderr == "error: no route from A to C: C cannot be reached from A in this layout\n"
    assert "Traceback" not in result.stderr


# ----------------------------------------------------------------------------------------------
# General promises: stderr for errors, no tracebacks, no ANSI when piped


def test_version(run):
    result = run(["--version"])
    assert result.exit_code == 0
    assert result.stdout.startswith("qroute ")


ERROR_SESSIONS = [
    ["route", "L99", "L1"],
    ["route", "L9", "L1", "--via", "nowhere"],
    ["route", "--format", "yaml", "L9"],
    ["route", "--pairs", "-"],
    ["show-qtable", "--goal", "nowhere"],
    ["show-rewards", "--goal", "nowhere", "--format", "csv"],
    ["show-rewards", "--rewards", "living-penalty"],
    ["show-policy", "--goal", "L1", "--format", "map"],
    ["train", "missing.yaml"],
    ["train", "LAYOUT", "--epsilon", "2"],
    ["train", "LAYOUT", "--seed", "-3"],
    ["train", "LAYOUT", "--episodes", "many"],
    ["train", "LAYOUT", "--method", "deep-q"],
    ["nonsense-command"],
]


@pytest.mark.parametrize("args", ERROR_SESSIONS, ids=[" ".join(a) for a in ERROR_SESSIONS])
def test_errors_go_to_stderr_without_traceback_or_ansi(run, trained_guitar, args):
    args = [GUITAR if a == "LAYOUT" else a for a in args]
    before = trained_guitar.read_bytes()
    result = run(args, input="L9 L1 extra\n")
    assert result.exit_code == 2, result.stderr
    assert result.stdout == ""
    assert result.stderr.startswith("error: ")
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr
    assert "\x1b" not in result.stderr
    assert trained_guitar.read_bytes() == before


def test_no_ansi_anywhere_in_a_session(run, islands):
    outputs = []
    for args in (
        ["train", GUITAR],
        ["route", "L9", "L1"],
        ["route", "L9", "--format", "json"],
        ["show-qtable", "--format", "table"],
        ["show-rewards", "--format", "table"],
        ["show-policy"],
        ["route", "A", "C", "--model", islands],
        ["route", "L0"],
    ):
        result = run(args)
        outputs.append(result.stdout + result.stderr)
        assert "Traceback" not in result.stderr
    assert all(o for o in outputs)
    assert not any("\x1b" in o for o in outputs)


def test_no_args_prints_usage_and_exits_2(run):
    result = run([])
    assert result.exit_code == 2
    assert "Usage" in result.output
    assert "train" in result.output and "route" in result.output
    assert "Traceback" not in result.output


def test_grid_layout_session(run, write_layout):
    path = write_layout("""
        name: aisle
        grid: |
          ....
          .##.
          ....
        stations:
          dock: [0, 0]
          pack: [2, 3]
        priorities:
          pack: 10
    """)
    assert run(["train", path]).exit_code == 0
    result = run(["route", "dock"])
    assert result.exit_code == 0
    stops = result.stdout.strip().split(" → ")
    assert stops[0] == "dock" and stops[-1] == "pack"  # the stations' names, not r0c0 and r2c3
    assert len(stops) == 6  # 5 moves around the shelving
    layout = load_layout(path)
    assert layout.names[layout.top_priority] == "pack"
    assert layout.index("r2c3") == layout.index("pack")
    drawn = run(["route", "dock", "pack", "--map"])
    assert drawn.exit_code == 0
    assert drawn.stdout.splitlines()[0].startswith("S")
    assert "G" in drawn.stdout.splitlines()[2]
    assert "\x1b" not in drawn.stdout


def test_subprocess_session_matches(tmp_path):
    """One real process end to end: the installed entry point behaves like the in-process runner."""
    env = dict(os.environ, QROUTE_MODEL=str(tmp_path / "sub.npz"))
    env.pop("NO_COLOR", None)
    train = subprocess.run(
        [sys.executable, "-m", "qroute", "train", str(GUITAR)], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120
    )
    assert train.returncode == 0, train.stderr
    assert train.stdout == ""
    route = subprocess.run([sys.executable, "-m", "qroute", "route", "L9", "L1"], capture_output=True, env=env, cwd=ROOT, timeout=120)
    assert route.returncode == 0
    assert route.stdout.decode("utf-8") == "L9 → L8 → L5 → L2 → L1\n"
    assert b"\x1b" not in route.stdout + route.stderr


def test_no_color_on_a_terminal_means_no_escape_codes_at_all():
    """A terminal gets styles; NO_COLOR (or a pipe) gets none, not even bold."""
    import io as _io

    from rich.text import Text

    from qroute.cli import Streams

    def shown(terminal: bool, no_color: bool) -> str:
        out = _io.StringIO()
        Streams(out, _io.StringIO(), terminal, False, no_color).console().print(Text("G", style="bold red"))
        return out.getvalue()

    assert "\x1b[" in shown(terminal=True, no_color=False)
    assert shown(terminal=True, no_color=True) == "G\n"
    assert shown(terminal=False, no_color=False) == "G\n"
