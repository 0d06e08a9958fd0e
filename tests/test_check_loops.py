"""`check` on models whose routes loop (issue 18: fast on an under-trained model, with the same
answers): the route lengths and the report against a walk of every pair, one move at a time."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS

from qroute.checking.optimality import check_model, route_lengths
from qroute.layouts.layout import load_layout, parse_layout_yaml
from qroute.learning import training
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.mdp.exact import shortest_distances
from qroute.model.trained import Model

OPEN = "grid: |\n  ......\n  .#..#.\n  ......\n  .##...\n  ......\n"


def walked(model: Model) -> np.ndarray:
    """(N, G) route lengths by walking each pair's greedy route move by move; inf if it loops."""
    layout = model.layout
    steps = np.ones(layout.move_count) if not layout.weighted else layout.distances
    lengths = np.full((layout.size, len(model.goals)), np.inf)
    for c, goal in enumerate(model.goals.tolist()):
        moves = model.best_moves[:, c]
        for start in range(layout.size):
            here, total, seen = start, 0.0, {start}
            while here != goal:
                move = int(moves[here])
                if move < 0:
                    break
                total += float(steps[move])
                here = int(layout.targets[move])
                if here in seen:
                    break
                seen.add(here)
            if here == goal:
                lengths[start, c] = total
    return lengths


def expected_report(model: Model, worst: int) -> tuple[int, int, int, list[tuple[int, int, float | None]]]:
    """(pairs, optimal, never arrive, worst pairs) from the walk, worst first, ties by start then goal."""
    best = shortest_distances(model.layout, model.goals, hops=not model.layout.weighted)
    lengths = walked(model)
    rows = []
    pairs = optimal = never = 0
    for start in range(model.layout.size):
        for c, goal in enumerate(model.goals.tolist()):
            if start == goal or not np.isfinite(best[start, c]):
                continue
            pairs += 1
            gap = lengths[start, c] - best[start, c]
            if not np.isfinite(gap):
                never += 1
            if gap <= 1e-6 * max(1.0, best[start, c]):
                optimal += 1
            else:
                rows.append((-gap, start, c, None if not np.isfinite(gap) else float(gap)))
    rows.sort(key=lambda r: (r[0], r[1], r[2]))
    return pairs, optimal, never, [(s, int(model.goals[c]), gap) for _, s, c, gap in rows[:worst]]


def random_model(layout, seed: int, levels: int) -> Model:
    """Q-values drawn from a few levels: many ties, so greedy routes loop, stall and wander."""
    plan = plan_training(layout, TrainingOptions())
    rng = np.random.default_rng(seed)
    q = rng.integers(0, levels, size=(layout.move_count, len(plan.goals))).astype(np.float32)
    return Model(layout, plan.goals, q, np.zeros(len(plan.goals), np.float32), plan.rewards, plan.slip, {}, {})


LAYOUTS_TRIED = {
    "grid": lambda: parse_layout_yaml(OPEN),
    "8-connected": lambda: parse_layout_yaml(OPEN + "moves: 8\n"),
    "graph": lambda: load_layout(GUITAR),
    "small-warehouse": lambda: load_layout(LAYOUTS / "small-warehouse.yaml"),
}


@pytest.mark.parametrize("name", list(LAYOUTS_TRIED))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_route_lengths_and_report_match_a_walk_on_random_policies(name, seed):
    layout = LAYOUTS_TRIED[name]()
    model = random_model(layout, seed, levels=2 + seed)
    lengths = route_lengths(model)
    assert lengths.shape == (layout.size, len(model.goals))
    np.testing.assert_allclose(lengths, walked(model), rtol=1e-12)  # inf where they loop
    if not layout.weighted:
        assert np.array_equal(lengths, walked(model))
    for worst in (0, 1, 5, 10**6):
        report = check_model(model, worst=worst)
        pairs, optimal, never, worst_pairs = expected_report(model, worst)
        assert (report.pairs, report.optimal, report.never_arrive) == (pairs, optimal, never)
        assert [(s, g) for s, g, _ in report.worst_pairs] == [(s, g) for s, g, _ in worst_pairs]
        gaps = [np.inf if gap is None else gap for _, _, gap in report.worst_pairs]
        np.testing.assert_allclose(gaps, [np.inf if gap is None else gap for _, _, gap in worst_pairs], rtol=1e-12)
        assert (report.worst_gap is None) == (never > 0)
    arrival = check_model(model, yardstick="arrival")
    assert arrival.optimal == pairs - never and arrival.never_arrive == never


@pytest.mark.parametrize("episodes", [1, 3, 8])
def test_an_under_trained_warehouse_check_matches_the_walk(episodes):
    layout = load_layout(LAYOUTS / "small-warehouse.yaml")
    model = training.train(plan_training(layout, TrainingOptions(episodes=episodes)))
    assert np.array_equal(route_lengths(model), walked(model))
    report = check_model(model, worst=7)
    pairs, optimal, never, worst_pairs = expected_report(model, 7)
    assert (report.pairs, report.optimal, report.never_arrive, report.worst_pairs) == (pairs, optimal, never, worst_pairs)


def test_a_subset_of_goals_reads_only_those_columns():
    model = random_model(parse_layout_yaml(OPEN), 3, levels=2)
    columns = np.array([5, 0, 17])
    assert np.array_equal(route_lengths(model, columns), walked(model)[:, columns])
    assert route_lengths(model, np.array([], dtype=np.int64)).shape == (model.layout.size, 0)
