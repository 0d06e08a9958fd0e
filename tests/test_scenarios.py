"""MovingAI scenario files: train the goals they name, check routes against their optimal lengths.
The optimal lengths here come from networkx's octile Dijkstra on maps nobody on the project drew."""

from __future__ import annotations

import json
import random
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from helpers import assert_clean_error
from test_movingai import DEN312D, header, map_rows, needs_shared_maps
from test_octile import octile_graph

from qroute.model.trained import load_model


def cell(name: str) -> tuple[int, int]:
    row, col = name[1:].split("c")
    return int(row), int(col)


def write_scenario(
    path: Path, rows: list[str], map_name: str, goals_per_bucket: int, starts: int, seed: int, version: str | None = "version 1"
) -> list[tuple[str, str, float]]:
    """A scenario file of ``goals_per_bucket`` goals, one bucket each, ``starts`` starts a goal, with
    networkx's octile lengths to 8 decimals as MovingAI writes them; returns (start, goal, length)."""
    graph = octile_graph(rows)
    rng = random.Random(seed)
    reverse = graph.reverse(copy=True)
    lines = [version] if version else []
    problems = []
    for bucket, goal in enumerate(rng.sample(sorted(graph.nodes), goals_per_bucket)):
        lengths = nx.single_source_dijkstra_path_length(reverse, goal)
        for start in rng.sample(sorted(lengths), min(starts, len(lengths))):
            (sr, sc), (gr, gc) = cell(start), cell(goal)
            lines.append(f"{bucket}\t{map_name}\t{len(rows[0])}\t{len(rows)}\t{sc}\t{sr}\t{gc}\t{gr}\t{lengths[start]:.8f}")
            problems.append((start, goal, lengths[start]))
    path.write_text("\n".join(lines) + "\n")
    return problems


def checked(run, scen, model, code=0):
    result = run(["check", "--scenarios", scen, "--model", model, "--format", "json"])
    assert result.exit_code == code, result.output
    return json.loads(result.stdout)


@needs_shared_maps
def test_den312d_scenario_trains_its_goals_and_passes_check(run, tmp_path):
    scen, model = tmp_path / "den312d.map.scen", tmp_path / "den.npz"
    problems = write_scenario(scen, map_rows(DEN312D), "dao/den312d.map", 4, 10, seed=7)
    result = run(["train", DEN312D, "--moves", "8", "--scenarios", scen, "--model", model])
    assert result.exit_code == 0, result.stderr
    assert "warning" not in result.stderr
    trained = load_model(model)
    assert [trained.layout.names[g] for g in trained.goals] == list(dict.fromkeys(goal for _, goal, _ in problems))
    report = checked(run, scen, model)
    assert report["lines"] == report["matched"] == len(problems) == 40
    assert report["worst_lines"] == [] and report["unroutable"] == [] and report["worst_gap"] < 1e-8
    text = run(["check", "--scenarios", scen, "--model", model])
    assert text.exit_code == 0 and text.stdout.startswith("matched 40 of 40 scenario lines")


def test_generated_map_scenario_without_version_line(run, tmp_path):
    rows = ["".join(".T"[int(b)] for b in row) for row in np.random.default_rng(5).random((20, 26)) < 0.25]
    path = tmp_path / "gen.map"
    path.write_text(header(20, 26) + "\n".join(rows) + "\n")
    scen, model = tmp_path / "gen.scen", tmp_path / "gen.npz"
    problems = write_scenario(scen, rows, "gen.map", 3, 12, seed=3, version=None)
    assert run(["train", path, "--moves", "8", "--scenarios", scen, "--model", model]).exit_code == 0
    report = checked(run, scen, model)
    assert report["matched"] == report["lines"] == len(problems)


def test_buckets_pick_the_goals_and_other_lines_are_unroutable(run, tmp_path):
    rows = ["." * 12] * 9
    path = tmp_path / "open.map"
    path.write_text(header(9, 12) + "\n".join(rows) + "\n")
    scen, model = tmp_path / "open.scen", tmp_path / "open.npz"
    problems = write_scenario(scen, rows, "open.map", 3, 4, seed=1)
    result = run(["train", path, "--moves", "8", "--scenarios", scen, "--bucket", "2", "--model", model])
    assert result.exit_code == 0, result.stderr
    assert [load_model(model).layout.names[g] for g in load_model(model).goals] == [problems[8][1]]
    report = checked(run, scen, model, code=1)
    assert (report["lines"], report["matched"]) == (12, 4)
    assert [u["line"] for u in report["unroutable"]] == list(range(2, 10))
    assert report["unroutable"][0]["error"].startswith(f"the model was not trained for goal '{problems[0][1]}'")


def test_four_move_model_misses_octile_lengths_and_says_why(run, tmp_path):
    rows = ["." * 10] * 10
    path = tmp_path / "open.map"
    path.write_text(header(10, 10) + "\n".join(rows) + "\n")
    scen, model = tmp_path / "open.scen", tmp_path / "four.npz"
    scen.write_text("version 1\n0\topen.map\t10\t10\t0\t0\t3\t4\t5.24264069\n0\topen.map\t10\t10\t0\t0\t3\t0\t3.00000000\n")
    assert run(["train", path, "--goal", "r4c3", "--goal", "r0c3", "--model", model]).exit_code == 0
    result = run(["check", "--scenarios", scen, "--model", model, "--format", "json"])
    assert result.exit_code == 1
    assert result.stderr == (
        f"warning: {scen}: scenario lengths assume 8-connected octile moves, and 'open' has 4 moves per cell "
        "(train it with --moves 8)\n"
        "error: 1 of 2 scenario lines were not routed at their optimal length\n"
    )  # (issue 21: exit 1 says why)
    report = json.loads(result.stdout)
    assert report["matched"] == 1 and report["worst_gap"] == pytest.approx(7 - 5.24264069)
    assert report["worst_lines"] == [{"line": 2, "start": "r0c0", "goal": "r4c3", "length": 7.0, "optimal": 5.24264069}]


def test_another_map_name_is_a_warning(run, tmp_path):
    path = tmp_path / "open.map"
    path.write_text(header(3, 3) + "...\n...\n...\n")
    scen, model = tmp_path / "s.scen", tmp_path / "m.npz"
    scen.write_text("version 1.0\n0 maps/other.map 3 3 0 0 2 2 2.82842712\n0 maps/other.map 3 3 0 1 2 2 2.41421356\n")
    result = run(["train", path, "--moves", "8", "--scenarios", scen, "--model", model])
    assert result.exit_code == 0
    assert result.stderr.startswith(
        f"warning: {scen}:2: the scenario names the map 'maps/other.map', not 'open.map', the file this model was trained on\n"
    )
    assert checked(run, scen, model)["matched"] == 2


@pytest.mark.parametrize(
    "line, message",
    [
        (
            "0\topen.map\t4\t3\t0\t0\t1\t1",
            "a scenario line has 9 fields (bucket map width height start_x start_y goal_x goal_y "
            "optimal_length), this one has 8: '0\\topen.map\\t4\\t3\\t0\\t0\\t1\\t1'",
        ),
        ("0 open.map 5 3 0 0 1 1 1.4", "the line says the map is 5 wide and 3 high, but 'open' is 4 wide and 3 high"),
        ("0 open.map 4 3 4 0 1 1 1.4", "the start (x 4, y 0: cell r0c4) is outside the 3 x 4 grid"),
        ("0 open.map 4 3 0 0 1 1 1.4", "the goal (x 1, y 1: cell r1c1) is blocked (shelving)"),
        ("0 open.map 4 3 0 -1 1 0 1", "start_y must be a whole number, 0 or more, got '-1'"),
        ("0 open.map 4 3 0 0 2 0 two", "optimal_length must be a number, 0 or more, got 'two'"),
    ],
)
def test_bad_lines_are_refused_with_their_line(line, message, run, tmp_path):
    path = tmp_path / "open.map"
    path.write_text(header(3, 4) + "....\n.@..\n....\n")
    scen, model = tmp_path / "bad.scen", tmp_path / "m.npz"
    scen.write_text(f"version 1\n0 open.map 4 3 0 0 3 2 3.41421356\n{line}\n")
    assert_clean_error(run(["train", path, "--moves", "8", "--scenarios", scen, "--model", model]), 2, f"{scen}:3: {message}")
    assert not model.exists()
    assert run(["train", path, "--moves", "8", "--goal", "r2c3", "--model", model]).exit_code == 0
    assert_clean_error(run(["check", "--scenarios", scen, "--model", model]), 2, f"{scen}:3: {message}")


def test_bad_version_and_option_mistakes(run, tmp_path, model_path):
    path = tmp_path / "open.map"
    path.write_text(header(2, 2) + "..\n..\n")
    scen = tmp_path / "s.scen"
    scen.write_text("version 2\n0 open.map 2 2 0 0 1 1 1.41421356\n")
    assert_clean_error(run(["train", path, "--scenarios", scen]), 2, f"{scen}:1: expected 'version 1' (or 'version 1.0'), got 'version 2'")
    scen.write_text("version 1\n0 open.map 2 2 0 0 1 1 1.41421356\n")
    assert_clean_error(
        run(["train", path, "--scenarios", scen, "--goal", "r0c0"]),
        2,
        "--goal and --scenarios do not go together: the scenario file names the goals",
    )
    assert_clean_error(run(["train", path, "--bucket", "1"]), 2, "--bucket picks lines of a scenario file: give it with --scenarios")
    assert_clean_error(
        run(["train", path, "--moves", "8", "--scenarios", scen, "--bucket", "3"]),
        2,
        f"{scen}: the scenario file has no line in bucket 3: nothing to train",
    )
    assert not model_path.exists()
