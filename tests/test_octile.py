"""8-connected (octile) grids: diagonal moves of sqrt(2), no corner cutting, routes as short as an
independent networkx octile Dijkstra finds them, on a real game map and on generated ones."""

from __future__ import annotations

import csv
import io
import json
import math
import random
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from helpers import GUITAR, assert_clean_error
from test_movingai import DEN312D, header, map_rows, needs_shared_maps

from qroute.errors import LayoutError
from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.mdp.octile import smallest_octile_gap

SQRT2 = math.sqrt(2.0)
STEPS = {(-1, 0): 1.0, (-1, 1): SQRT2, (0, 1): 1.0, (1, 1): SQRT2, (1, 0): 1.0, (1, -1): SQRT2, (0, -1): 1.0, (-1, -1): SQRT2}


def octile_graph(rows: list[str], floor: str = ".GS") -> nx.DiGraph:
    """MovingAI's octile moves, written from the benchmark's rules: a diagonal needs both cells
    beside it passable."""

    def free(r, c):
        return 0 <= r < len(rows) and 0 <= c < len(rows[r]) and rows[r][c] in floor

    graph = nx.DiGraph()
    for r, row in enumerate(rows):
        for c, _ in enumerate(row):
            if not free(r, c):
                continue
            graph.add_node(f"r{r}c{c}")
            for (dr, dc), length in STEPS.items():
                if free(r + dr, c + dc) and free(r + dr, c) and free(r, c + dc):
                    graph.add_edge(f"r{r}c{c}", f"r{r + dr}c{c + dc}", weight=length)
    return graph


def routes_by_distance(run, model: Path, graph: nx.DiGraph, goals: list[str]) -> int:
    """Every connected (start, goal) pair: the route is a walk along octile moves and its distance is
    networkx's octile Dijkstra distance (to 1e-9). Returns the number of pairs."""
    reverse = graph.reverse(copy=True)
    pairs, expected = [], []
    for goal in goals:
        for start, length in sorted(nx.single_source_dijkstra_path_length(reverse, goal).items()):
            if start != goal:
                pairs.append((start, goal))
                expected.append(length)
    text = "".join(f"{start}\t{goal}\n" for start, goal in pairs)
    result = run(["route", "--pairs", "-", "--format", "csv", "--model", model], input=text)
    assert result.exit_code == 0, result.stderr[-2000:]
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert len(rows) == len(pairs)
    wrong = []
    for (start, goal), length, row in zip(pairs, expected, rows):
        stops = row["route"].split(">")
        walked = sum(graph.edges[a, b]["weight"] for a, b in zip(stops, stops[1:]) if graph.has_edge(a, b))
        ok = (
            (stops[0], stops[-1]) == (start, goal)
            and all(graph.has_edge(a, b) for a, b in zip(stops, stops[1:]))
            and abs(walked - length) <= 1e-9 * length
            and abs(float(row["distance"]) - length) <= 1e-9 * length
        )
        if not ok:
            wrong.append((start, goal, length, row["distance"]))
    assert not wrong, f"{len(wrong)} of {len(pairs)} routes are not shortest by octile distance, e.g. {wrong[:3]}"
    return len(pairs)


def train(run, path, model, *extra):
    result = run(["train", path, "--model", model, *extra])
    assert result.exit_code == 0, result.stderr
    return result


# ----------------------------------------------------------------------------------------------
# The moves


def test_eight_moves_in_compass_order_with_sqrt2_diagonals():
    layout = parse_layout_yaml("moves: 8\ngrid: |\n  ...\n  ...\n  ...\n")
    centre = layout.index("r1c1")
    moves = layout.moves_from(centre)
    assert [layout.names[int(t)] for t in layout.targets[moves.start : moves.stop]] == [
        "r0c1",
        "r0c2",
        "r1c2",
        "r2c2",
        "r2c1",
        "r2c0",
        "r1c0",
        "r0c0",
    ]  # N NE E SE S SW W NW
    assert layout.distances[moves.start : moves.stop].tolist() == [1.0, SQRT2] * 4
    assert layout.weighted


def test_no_corner_cutting():
    layout = parse_layout_yaml("moves: 8\ngrid: |\n  .#.\n  ...\n  #..\n")
    here = layout.index("r1c1")
    moves = layout.moves_from(here)
    # NE and NW pass the blocked r0c1; SW passes r2c0 (blocked itself); SE has both sides floor
    assert [layout.names[int(t)] for t in layout.targets[moves.start : moves.stop]] == ["r1c2", "r2c2", "r2c1", "r1c0"]


def test_arrow_cells_are_left_only_by_their_arrow():
    layout = parse_layout_yaml("moves: 8\ngrid: |\n  ...\n  .>.\n  ...\n")
    moves = layout.moves_from(layout.index("r1c1"))
    assert [layout.names[int(t)] for t in layout.targets[moves.start : moves.stop]] == ["r1c2"]
    into = [layout.names[int(s)] for s, t in zip(layout.sources, layout.targets) if layout.names[int(t)] == "r1c1"]
    assert sorted(into) == ["r0c0", "r0c1", "r0c2", "r1c0", "r1c2", "r2c0", "r2c1", "r2c2"]


def test_four_moves_stay_the_default_and_leave_the_spec_as_it_was():
    four = parse_layout_yaml("grid: |\n  ...\n  ...\n")
    written = parse_layout_yaml("moves: 4\ngrid: |\n  ...\n  ...\n")
    assert "moves" not in four.spec and four.content_hash == written.content_hash
    assert not four.weighted and four.move_count == 14


@pytest.mark.parametrize("value", ["5", "eight", "true", "[8]"])
def test_unknown_moves_value_is_refused_with_its_line(value, write_layout):
    path = write_layout(f"name: x\ngrid: |\n  ..\nmoves: {value}\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value).startswith(f"{path}:4: 'moves' must be 4 (north, east, south, west) or 8 (with the diagonals), got ")


def test_moves_option_is_refused_for_graph_layouts(run, model_path):
    assert_clean_error(
        run(["train", GUITAR, "--moves", "8"]),
        2,
        f"--moves applies to grid layouts and MovingAI maps; {GUITAR} lists its locations and their moves",
    )
    assert not model_path.exists()


# ----------------------------------------------------------------------------------------------
# Routes against networkx


@needs_shared_maps
def test_den312d_routes_equal_networkx_octile_dijkstra(run, tmp_path):
    graph = octile_graph(map_rows(DEN312D))
    goals = random.Random(312).sample(sorted(graph.nodes), 6)
    model = tmp_path / "den.npz"
    args = ["train", DEN312D, "--moves", "8", "--model", model]
    for goal in goals:
        args += ["--goal", goal]
    result = run(args)
    assert result.exit_code == 0, result.stderr
    assert "follow a shortest route (distance)" in result.stderr
    assert routes_by_distance(run, model, graph, goals) > 6 * 2000
    check = run(["check", "--model", model])
    assert check.exit_code == 0, check.output


@pytest.mark.parametrize("seed", [1, 2])
def test_generated_maps_route_by_octile_distance(seed, run, tmp_path):
    rng = np.random.default_rng(seed)
    rows = ["".join(".@"[int(b)] for b in row) for row in (rng.random((24, 30)) < 0.3)]
    path = tmp_path / "gen.map"
    path.write_text(header(24, 30) + "\n".join(rows) + "\n")
    graph = octile_graph(rows)
    model = tmp_path / "gen.npz"
    train(run, path, model, "--moves", "8")
    goals = random.Random(seed).sample(sorted(graph.nodes), 8)
    assert routes_by_distance(run, model, graph, goals) > 8 * 100


def test_yaml_moves_8_route_json_distance_has_full_precision(run, write_layout, tmp_path):
    path = write_layout("grid: |\n  ....\n  ....\n  ....\nmoves: 8\n")
    model = tmp_path / "m.npz"
    train(run, path, model)
    result = run(["route", "r0c0", "r2c3", "--format", "json", "--model", model])
    assert result.exit_code == 0, result.stderr
    answer = json.loads(result.stdout)
    assert answer["hops"] == 3 and answer["distance"] == pytest.approx(1.0 + 2 * SQRT2, rel=1e-15, abs=0)
    assert '"distance": 3.82842712474619' in result.stdout  # all of float64's digits, not a rounded 3.83


# ----------------------------------------------------------------------------------------------
# float32: the smallest difference between two octile route lengths


def brute_force_gap(longest: float) -> float:
    """min |2m - b sqrt(2)| over whole m, b >= 1 with both routes (2m straight, b diagonal) at most ``longest``."""
    best = 1.0
    for b in range(1, int(longest / SQRT2) + 1):
        for m in range(1, int(longest // 2) + 1):
            gap = abs(2 * m - b * SQRT2)
            if gap > 0:
                best = min(best, gap)
    return best


@pytest.mark.parametrize("longest", [2.0, 10.0, 57.0, 60.0, 200.0, 350.0])
def test_smallest_gap_matches_a_bounded_search(longest):
    assert smallest_octile_gap(longest).gap == pytest.approx(brute_force_gap(longest), rel=1e-9)


def test_smallest_gap_names_the_two_routes():
    found = smallest_octile_gap(1000.0)
    assert (found.straight, found.diagonal) == (816, 577)
    assert found.gap == pytest.approx(abs(816 - 577 * SQRT2), rel=1e-9)


def test_octile_values_float32_cannot_tell_apart_are_refused(run, write_layout, model_path):
    # a large goal reward puts the values where float32's steps exceed the gap between octile routes;
    # forced to float32 the training is refused, with options that work (each followed in
    # test_precision_advice.py)
    path = write_layout("grid: |\n  " + "." * 60 + "\n  " + "." * 60 + "\nmoves: 8\nrewards: {goal: 100000}\n")
    result = run(["train", path, "--precision", "float32"])
    assert_clean_error(
        result,
        2,
        f"{path}: two routes on this 8-connected grid may differ in length by only 0.0172 (58 straight "
        "moves against 41 diagonal ones), and at the living penalty 1 that is too little for float32 to tell "
        "apart at route values of 100000 (it needs 0.5); use --goal-reward 2000, --living-penalty 50, or --moves 4; "
        "or train with --precision float64 (twice the memory)",
    )
    assert not model_path.exists()


def test_octile_values_float32_cannot_tell_apart_train_in_float64(run, write_layout, model_path):
    path = write_layout("grid: |\n  " + "." * 60 + "\n  " + "." * 60 + "\nmoves: 8\nrewards: {goal: 100000}\n")
    result = run(["train", path])
    assert result.exit_code == 0, result.stderr
    assert (
        "; Q-values in float64, twice the memory of float32, about 69 MB in all (float32 cannot tell this layout's routes "
        "apart: two routes on this 8-connected grid may differ in length by only 0.0172 (58 straight moves against 41 "
        "diagonal ones), and at the living penalty 1 that is too little for float32 to tell apart at route values of "
        "100000 (it needs 0.5))\n"
    ) in result.stderr
    assert "shortest routes: 14,280 of 14,280 trained pairs (100.0%)" in result.stderr
    assert "Q-values float64 (8 bytes each" in run(["info"]).stdout


def test_route_map_draws_diagonal_steps(run, write_layout, tmp_path):
    path = write_layout("grid: |\n  ....\n  ....\n  ....\nmoves: 8\n")
    model = tmp_path / "m.npz"
    train(run, path, model)
    result = run(["route", "r0c0", "r2c2", "--map", "--model", model])
    assert result.exit_code == 0, result.stderr
    assert result.stdout.splitlines()[:3] == ["S...", ".↘..", "..G."]
