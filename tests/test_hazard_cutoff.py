"""Issue 18: a hazard wall that cuts routes off is said before training, not discovered after it."""

from __future__ import annotations

import pytest

from qroute.layouts.layout import load_layout

WALL = """
name: walled
grid: |
  ....
  ....
  ....
stations: {Start: [0, 0], Goal: [2, 3]}
actions: compass
hazards: {r1c0: -100, r1c1: -100, r1c2: -100, HOLE}
rewards: {scheme: living-penalty, goal: 0, living_penalty: 1}
"""


def test_a_hazard_wall_between_start_and_goal_is_warned_about_before_training(run, write_layout, model_path):
    layout = write_layout(WALL.replace("HOLE", "r1c3: -100"))
    result = run(["train", layout, "--goal", "Goal"])
    assert result.exit_code == 0, result.stderr
    warning = (
        f"warning: {layout}: the hazards (4 cells, worth -100) cut 4 (start, goal) pairs off, e.g. 'Start' -> 'Goal': "
        "every route between them crosses a hazard, so no training can learn one; leave a gap in the hazards to keep those routes"
    )
    lines = result.stderr.splitlines()
    assert warning in lines
    assert lines.index(warning) < next(i for i, line in enumerate(lines) if line.startswith("trained "))  # before training
    assert (
        run(["route", "Start", "Goal"]).stderr == "error: no route from Start to Goal: Goal cannot be reached from Start in this layout\n"
    )
    # --quiet keeps warnings
    quiet = run(["train", layout, "--goal", "Goal", "-q"])
    assert quiet.stderr.splitlines() == [warning]


def test_following_the_advice_removes_the_warning(run, write_layout):
    gap = write_layout(WALL.replace(", HOLE", ""), "gap.yaml")
    result = run(["train", gap, "--goal", "Goal"])
    assert result.exit_code == 0 and "warning" not in result.stderr, result.stderr
    assert run(["route", "Start", "Goal"]).stdout.split()[-1] == "Goal"


@pytest.mark.parametrize("name", ["cliff-walking.yaml", "aima-4x3.yaml", "frozen-lake-4x4.yaml"])
def test_the_shipped_hazard_worlds_cut_nothing_off(name):
    from helpers import LAYOUTS

    from qroute.mdp.hazards import cut_off_warning

    layout = load_layout(LAYOUTS / name)
    import numpy as np

    assert cut_off_warning(layout, np.arange(layout.size)) is None
