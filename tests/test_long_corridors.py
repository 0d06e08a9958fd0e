"""Long winding corridors: band-by-band sweeps carry values along a whole maze in a few episodes,
Q-learning from "no route known" (the floor value), and the same Q-values as all-at-once sweeps."""

from __future__ import annotations

import sys

import networkx as nx
import numpy as np
import pytest
from helpers import ROOT
from test_optimality import oracle_graph

import qroute.learning.training
from qroute.checking.optimality import check_model
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import _learn_from_floor, sweep_orders, train
from qroute.mdp.environment import Q_DTYPE

sys.path.insert(0, str(ROOT / "benchmarks"))
from mazes import far_apart, maze_rows, write_maze  # noqa: E402


@pytest.fixture(scope="module")
def maze_128(tmp_path_factory):
    """A 128 x 128 depth-first-search maze (8,191 floor cells) and 5 goals far apart."""
    path = tmp_path_factory.mktemp("maze") / "maze-128.yaml"
    cells, goals = write_maze(path, 64, goals=5, seed=3)
    assert cells == 64 * 64 + 64 * 64 - 1  # a spanning tree: one corridor cell per tree edge
    return load_layout(path), tuple(goals)


def test_maze_generator_is_seeded_and_a_tree():
    assert maze_rows(8, seed=1) == maze_rows(8, seed=1)
    assert maze_rows(8, seed=1) != maze_rows(8, seed=2)
    rows = maze_rows(8, seed=1)
    floor = sum(r.count(".") for r in rows)
    moves = sum(1 for r in range(len(rows)) for c in range(len(rows) - 1) if rows[r][c] == rows[r][c + 1] == ".")
    moves += sum(1 for r in range(len(rows) - 1) for c in range(len(rows)) if rows[r][c] == rows[r + 1][c] == ".")
    assert moves == floor - 1  # connected (far_apart reaches every cell) with no cycle
    assert len(far_apart(rows, 3)) == 3


def test_maze_learns_every_route_in_a_handful_of_episodes(maze_128):
    layout, goals = maze_128
    plan = plan_training(layout, TrainingOptions(goals=goals))
    assert plan.longest_route > 3000  # values would need thousands of all-at-once episodes
    assert len(sweep_orders(layout, len(goals), plan.longest_route)) == 2  # band by band
    model = train(plan)
    assert model.training["converged"] is True
    assert model.training["episodes"] <= 6
    # every greedy move goes one hop closer to its goal by networkx's count, so every route is shortest
    reverse = oracle_graph(layout).reverse(copy=True)
    for column, goal in enumerate(model.goals):
        hops = nx.single_source_shortest_path_length(reverse, int(goal))
        assert len(hops) == layout.size
        steps = [hops[int(model.next_hops[s, column])] - hops[s] for s in range(layout.size) if s != goal]
        assert steps == [-1] * (layout.size - 1)
    report = check_model(model, hops=plan.hops)
    assert report.optimal == report.pairs == 5 * (layout.size - 1)


def test_banded_and_all_at_once_sweeps_learn_the_same_values(maze_128, monkeypatch):
    layout, goals = maze_128
    goals = goals[:2]
    banded = train(plan_training(layout, TrainingOptions(goals=goals)))
    monkeypatch.setattr(qroute.learning.training, "BAND_VALUES", 1 << 60)  # never band by band
    plan = plan_training(layout, TrainingOptions(goals=goals))
    assert len(sweep_orders(layout, len(goals), plan.longest_route)) == 1
    whole = train(plan)
    assert whole.training["episodes"] > 10 * banded.training["episodes"]
    assert whole.training["converged"] and banded.training["converged"]
    # living penalty, gamma 1: every Q-value converges to goal reward minus distance-to-go
    assert np.abs(whole.q.astype(np.float64) - banded.q).max() < 0.25
    assert np.array_equal(whole.next_hops, banded.next_hops)


def test_unreachable_pairs_stay_at_the_floor_and_training_converges(write_layout):
    layout = load_layout(
        write_layout("""
        locations: [A, B, C, D, E]
        adjacency: {A: [B], B: [C], D: [E]}
    """)
    )
    plan = plan_training(layout, TrainingOptions(rewards="living-penalty"))
    model = train(plan)
    assert model.training["converged"] is True and model.training["episodes"] < plan.budget
    env = model.environment
    column = model.column(layout.index("C"))
    values = {
        layout.names[int(layout.sources[m])] + layout.names[int(layout.targets[m])]: float(model.q[m, column])
        for m in range(layout.move_count)
    }
    assert values == {"AB": 997.0, "BA": 996.0, "BC": 998.0, "CB": 997.0, "DE": float(env.stuck_value), "ED": float(env.stuck_value)}


def test_learning_from_the_floor_replaces_then_averages_and_ignores_uninformed_targets():
    floor = Q_DTYPE(-1e6)
    current = np.array([[floor, floor], [10.0, floor]], dtype=Q_DTYPE)
    target = np.array([[5.0, floor - 1], [20.0, 7.0]], dtype=Q_DTYPE)
    informed = np.array([[True, False], [True, True]])
    worst = _learn_from_floor(current, target.copy(), informed, Q_DTYPE(0.5), floor, measure=True)
    # first informed target replaces the floor exactly; a known value moves halfway; uninformed stays
    assert current.tolist() == [[5.0, float(floor)], [15.0, 7.0]]
    assert worst.tolist() == pytest.approx([5.0 - float(floor), 7.0 - float(floor)])  # each goal's own
    assert _learn_from_floor(current, target.copy(), informed, Q_DTYPE(0.5), floor, measure=False).tolist() == [0.0, 0.0]


def test_floor_start_is_only_for_deterministic_q_learning_that_tries_every_move(write_layout):
    layout = load_layout(
        write_layout("""
        locations: [A, B, C]
        adjacency: {A: [B], B: [C]}
    """)
    )
    # one episode: under the floor start, A -> B still knows nothing (B's value was not known yet)
    # while B -> C arrived; all at once, from zero, both moves learn from their targets with alpha
    first = train(plan_training(layout, TrainingOptions(rewards="living-penalty", goals=("C",), episodes=1)))
    ab = int(np.flatnonzero((layout.sources == 0) & (layout.targets == 1))[0])
    bc = int(np.flatnonzero((layout.sources == 1) & (layout.targets == 2))[0])
    assert first.q[bc, 0] == Q_DTYPE(998.0)
    assert first.q[ab, 0] == first.environment.stuck_value
    explored = train(plan_training(layout, TrainingOptions(rewards="living-penalty", goals=("C",), episodes=1, epsilon=0.5)))
    assert explored.q[ab, 0] > first.environment.stuck_value  # optimistic start when robots choose what to try


def test_same_seed_same_q_with_bands_and_exploration(maze_128):
    layout, goals = maze_128
    options = TrainingOptions(goals=goals[:1], epsilon=0.5, seed=11, episodes=8)
    a = train(plan_training(layout, options))
    b = train(plan_training(layout, options))
    assert a.q.tobytes() == b.q.tobytes()
    c = train(plan_training(layout, TrainingOptions(goals=goals[:1], epsilon=0.5, seed=12, episodes=8)))
    assert c.q.tobytes() != a.q.tobytes()
