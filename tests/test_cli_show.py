"""`show-qtable`, `show-rewards` and `show-policy`: exact tables, every format, no ANSI when piped."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
from helpers import GUITAR, assert_clean_error

from qroute.model.trained import load_model

GUITAR_MOVES = [
    ("L1", "L2"),
    ("L2", "L1"),
    ("L2", "L3"),
    ("L2", "L5"),
    ("L3", "L2"),
    ("L3", "L6"),
    ("L4", "L7"),
    ("L5", "L2"),
    ("L5", "L8"),
    ("L6", "L3"),
    ("L7", "L4"),
    ("L7", "L8"),
    ("L8", "L5"),
    ("L8", "L7"),
    ("L8", "L9"),
    ("L9", "L8"),
]


# ----------------------------------------------------------------------------------------------
# show-qtable, show-rewards, show-policy


def parse_csv(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text)))


def test_show_qtable_one_goal_csv(run, trained_guitar):
    result = run(["show-qtable", "--goal", "L1", "--format", "csv"])
    assert result.exit_code == 0
    rows = parse_csv(result.stdout)
    assert rows[0] == ["goal", "from", "to", "q"]
    body = rows[1:]
    assert len(body) == 16 + 1
    assert all(r[0] == "L1" for r in body)
    assert sorted((r[1], r[2]) for r in body) == sorted(GUITAR_MOVES + [("L1", "L1")])
    # the values are the model's float32 Q-values, written so that they read back exactly
    model = load_model(trained_guitar)
    layout = model.layout
    column = model.column(layout.index("L1"))
    expected = {
        (layout.names[s], layout.names[int(layout.targets[m])]): model.q[m, column]
        for s in range(layout.size)
        for m in layout.moves_from(s)
    }
    expected[("L1", "L1")] = model.q_stay[column]
    for _, a, b, q in body:
        assert np.float32(q) == expected[(a, b)]
    values = {(a, b): float(q) for _, a, b, q in body}
    assert values[("L2", "L1")] > values[("L2", "L3")]  # the move toward the goal is worth most
    assert values[("L1", "L1")] == max(values.values())  # staying at the goal is worth most of all


def test_show_qtable_csv_without_goal_covers_every_trained_goal(run, trained_guitar):
    result = run(["show-qtable", "--format", "csv"])
    assert result.exit_code == 0
    rows = parse_csv(result.stdout)
    assert rows[0] == ["goal", "from", "to", "q"]
    body = rows[1:]
    assert len(body) == 9 * (16 + 1)
    goals = {r[0] for r in body}
    assert goals == {f"L{i}" for i in range(1, 10)}
    for goal in goals:
        pairs = sorted((r[1], r[2]) for r in body if r[0] == goal)
        assert pairs == sorted(GUITAR_MOVES + [(goal, goal)])


def test_show_qtable_json_lines(run, trained_guitar):
    result = run(["show-qtable", "--format", "json"])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert len(lines) == 9 * 17
    objects = [json.loads(line) for line in lines]
    assert all(set(o) == {"goal", "from", "to", "q"} and isinstance(o["q"], (int, float)) for o in objects)
    assert {(o["goal"], o["from"], o["to"]) for o in objects} == {
        (g, a, b) for g in (f"L{i}" for i in range(1, 10)) for a, b in GUITAR_MOVES + [(g, g)]
    }


def test_show_qtable_json_one_goal(run, trained_guitar):
    result = run(["show-qtable", "--goal", "L6", "--format", "json"])
    lines = result.stdout.splitlines()
    assert len(lines) == 17
    assert all(json.loads(line)["goal"] == "L6" for line in lines)


def test_show_qtable_unknown_goal(run, trained_guitar):
    assert_clean_error(
        run(["show-qtable", "--goal", "L99", "--format", "csv"]), 2, "unknown location 'L99' in layout 'guitar-factory'; did you mean L9?"
    )


def test_show_qtable_without_model(run, model_path):
    assert_clean_error(run(["show-qtable"]), 2, f"{model_path}: no model there; train one first with 'qroute train LAYOUT'")


def test_show_qtable_table_has_no_ansi_when_not_a_terminal(run, trained_guitar):
    result = run(["show-qtable", "--format", "table"])
    assert result.exit_code == 0
    assert "Q-values for goal L6" in result.stdout
    assert "(stay)" in result.stdout
    assert "\x1b" not in result.stdout


def test_show_qtable_default_format_when_piped_is_csv(run, trained_guitar):
    result = run(["show-qtable", "--goal", "L1"])
    assert result.exit_code == 0
    assert result.stdout.startswith("goal,from,to,q\n")


SHOW_REWARDS_L6 = """goal,from,to,reward
L6,L1,L2,1
L6,L2,L1,1
L6,L2,L3,1
L6,L2,L5,1
L6,L3,L2,1
L6,L3,L6,1
L6,L4,L7,1
L6,L5,L2,1
L6,L5,L8,1
L6,L6,L3,1
L6,L6,L6,999
L6,L7,L4,1
L6,L7,L8,1
L6,L8,L5,1
L6,L8,L7,1
L6,L8,L9,1
L6,L9,L8,1
"""


def test_show_rewards_goal_l6_csv(run, trained_guitar):
    result = run(["show-rewards", "--goal", "L6", "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == SHOW_REWARDS_L6
    assert result.stderr == ""


def test_show_rewards_from_layout_file_without_model(run, model_path):
    result = run(["show-rewards", "--layout", GUITAR, "--goal", "L6", "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == SHOW_REWARDS_L6
    assert not model_path.exists()


def test_show_rewards_table_has_no_ansi(run, trained_guitar):
    result = run(["show-rewards", "--goal", "L6", "--format", "table"])
    assert result.exit_code == 0
    assert "Rewards for goal L6" in result.stdout
    assert "999 (stay)" in result.stdout
    assert "\x1b" not in result.stdout


def test_show_policy_csv(run, trained_guitar):
    result = run(["show-policy", "--goal", "L1", "--format", "csv"])
    assert result.exit_code == 0
    assert result.stdout == "location,next\nL1,\nL2,L1\nL3,L2\nL4,L7\nL5,L2\nL6,L3\nL7,L8\nL8,L5\nL9,L8\n"
