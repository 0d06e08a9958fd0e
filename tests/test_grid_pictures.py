"""Grid pictures: `route --map` and `show-policy` (map, CSV, JSON lines) on a drawn grid with one-way
cells, checked against the learned routes and the shortest routes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import networkx as nx
import pytest
from helpers import ROOT, assert_clean_error
from test_grid import grid_graph, train_ok

# ----------------------------------------------------------------------------------------------
# route --map and show-policy pictures
#
# A loop around a shelf with one-way cells, every floor cell able to reach r0c0, each along one
# shortest route only (so the learned policy is unique):
#   r2c1 '>' forbids the short way west along the bottom, r1c4 'v' and r2c4 '<' make a one-way hook.

LOOP = """
    name: loop
    grid: |
      ....@
      .##.v
      .>..<
    stations:
      Home: [0, 0]
      Hook: [1, 4]
    priorities:
      Home: 10
"""
LOOP_POLICY = "G←←←#\n↑##↑↓\n↑→→↑←\n"


@pytest.fixture
def trained_loop(run, write_layout, model_path):
    path = write_layout(LOOP)
    result = train_ok(run, path)
    assert "shortest routes: 132 of 132 trained pairs (100.0%)" in result.stderr
    return path


def test_route_map_draws_start_goal_and_arrows(run, trained_loop):
    result = run(["route", "Hook", "Home", "--map"])
    assert result.exit_code == 0
    assert result.stderr == ""
    assert result.stdout == ("G←←←#\n.##↑S\n.>.↑←\nHook → r2c4 → r2c3 → r1c3 → r0c3 → r0c2 → r0c1 → Home\n")
    assert "\x1b" not in result.stdout


def test_route_map_with_default_goal_keeps_one_way_cells_drawn(run, trained_loop):
    result = run(["route", "r2c2", "--map"])
    assert result.exit_code == 0
    assert result.stdout == "G←←←#\n.##↑v\n.>S↑<\nr2c2 → r2c3 → r1c3 → r0c3 → r0c2 → r0c1 → Home\n"


def test_route_map_on_a_list_layout_exits_2(run, trained_guitar):
    assert_clean_error(run(["route", "L9", "L1", "--map"]), 2, "--map draws grid layouts only; this layout is a list of locations")


def test_route_map_on_an_ascii_terminal_is_not_a_traceback(trained_loop, model_path):
    env = dict(os.environ, QROUTE_MODEL=str(model_path), PYTHONIOENCODING="ascii")
    proc = subprocess.run(
        [sys.executable, "-m", "qroute", "route", "r2c2", "Home", "--map"], capture_output=True, env=env, cwd=ROOT, timeout=120
    )
    assert "Traceback" not in proc.stderr.decode("utf-8", "replace")
    assert proc.returncode == 0
    assert proc.stdout.decode("ascii").splitlines()[-1] == "r2c2 -> r2c3 -> r1c3 -> r0c3 -> r0c2 -> r0c1 -> Home"


def test_show_policy_map_is_the_arrow_picture(run, trained_loop):
    result = run(["show-policy", "--goal", "Home", "--format", "map"])
    assert result.exit_code == 0
    assert result.stdout == LOOP_POLICY
    assert "\x1b" not in result.stdout
    assert run(["show-policy", "--goal", "r0c0", "--format", "map"]).stdout == LOOP_POLICY
    assert run(["show-policy", "--format", "map"]).stdout == LOOP_POLICY  # default: the top priority


def test_show_policy_arrows_follow_shortest_routes_for_every_goal(run, trained_loop):
    """Every arrow is one step along a shortest route (networkx), for every goal of the loop."""
    graph = grid_graph(["....@", ".##.v", ".>..<"])
    step = {"↑": (-1, 0), "↓": (1, 0), "←": (0, -1), "→": (0, 1)}
    for goal in sorted(graph.nodes):
        to_goal = nx.single_source_shortest_path_length(graph.reverse(), goal)
        picture = run(["show-policy", "--goal", goal, "--format", "map"]).stdout.splitlines()
        for r, line in enumerate(picture):
            for c, char in enumerate(line):
                here = f"r{r}c{c}"
                if here not in graph:
                    assert char == "#"
                elif here == goal:
                    assert char == "G"
                else:
                    there = f"r{r + step[char][0]}c{c + step[char][1]}"
                    assert graph.has_edge(here, there) and to_goal[there] == to_goal[here] - 1, (goal, here, char)


def test_show_policy_piped_default_is_csv(run, trained_loop):
    result = run(["show-policy", "--goal", "Home"])
    assert result.exit_code == 0
    assert result.stdout == (
        "location,next\n"
        "Home,\n"
        "r0c1,Home\n"
        "r0c2,r0c1\n"
        "r0c3,r0c2\n"
        "r1c0,Home\n"
        "r1c3,r0c3\n"
        "Hook,r2c4\n"
        "r2c0,r1c0\n"
        "r2c1,r2c2\n"
        "r2c2,r2c3\n"
        "r2c3,r1c3\n"
        "r2c4,r2c3\n"
    )


def test_show_policy_json_lines(run, trained_loop):
    result = run(["show-policy", "--goal", "Home", "--format", "json"])
    assert result.exit_code == 0
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(rows) == 12
    assert rows[0] == {"location": "Home", "next": None}  # no next step at the goal: null
    assert rows[6] == {"location": "Hook", "next": "r2c4"}
    assert (
        {row["location"]: row["next"] or "" for row in rows}
        == dict(  # csv writes null as empty
            line.split(",") for line in run(["show-policy", "--goal", "Home"]).stdout.splitlines()[1:]
        )
    )


def test_show_policy_map_on_a_list_layout_exits_2(run, trained_guitar):
    assert_clean_error(
        run(["show-policy", "--goal", "L1", "--format", "map"]), 2, "--format map draws grid layouts only; use csv, tsv or json"
    )


def test_show_policy_marks_cells_that_cannot_reach_the_goal(run, write_layout):
    # r1c4 'v' can only go to r2c4, a '>' facing the edge: neither can reach r0c0.
    path = write_layout("grid: |\n  ....@\n  .##.v\n  .>..>\n")
    train_ok(run, path)
    assert run(["show-policy", "--goal", "r0c0", "--format", "map"]).stdout == "G←←←#\n↑##↑?\n↑→→↑?\n"
    rows = dict(line.split(",") for line in run(["show-policy", "--goal", "r0c0"]).stdout.splitlines()[1:])
    assert rows["r1c4"] == "" and rows["r2c4"] == ""
