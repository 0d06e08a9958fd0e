"""The exact yardsticks (scipy.sparse.csgraph) against networkx, the check's report against a
walk of every greedy route, and the progress reports of long phases."""

from __future__ import annotations

import subprocess
import sys

import networkx as nx
import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS, ROOT
from test_optimality import oracle_graph, random_layout_yaml

import qroute.learning.training
import qroute.mdp.exact
import qroute.progress
from qroute.checking.optimality import check_model
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.mdp.exact import bellman_values, breadth_first_bands, shortest_distances
from qroute.model.trained import Model


def islands_yaml(seed: int, weighted: bool) -> str:
    """Two random layouts side by side (no move between them), so that some pairs are unreachable."""
    first, _ = random_layout_yaml(seed, sizes=(12, 25), weighted=weighted)
    second, _ = random_layout_yaml(seed + 1000, sizes=(5, 10), weighted=weighted)

    def part(text: str, prefix: str) -> tuple[list[str], list[str], list[str]]:
        lines = text.splitlines()
        names = lines[1][len("locations: [") : -1].split(", ")
        rename = {n: prefix + n for n in names}
        body = {"adjacency": [], "one_way": []}
        section = None
        for line in lines[2:]:
            if not line.startswith(" "):
                section = line.rstrip(":")
                continue
            for old, new in sorted(rename.items(), key=lambda kv: -len(kv[0])):
                line = line.replace(old, new)
            body[section].append(line)
        return [rename[n] for n in names], body["adjacency"], body["one_way"]

    a_names, a_adj, a_one = part(first, "A")
    b_names, b_adj, b_one = part(second, "B")
    lines = [f"name: islands-{seed}", f"locations: [{', '.join(a_names + b_names)}]", "adjacency:", *a_adj, *b_adj]
    if a_one or b_one:
        lines += ["one_way:", *a_one, *b_one]
    return "\n".join(lines) + "\n"


def networkx_distances(layout, goals, weighted: bool) -> np.ndarray:
    reverse = oracle_graph(layout).reverse(copy=True)
    expected = np.full((layout.size, len(goals)), np.inf)
    for column, goal in enumerate(goals):
        found = nx.single_source_dijkstra_path_length(reverse, goal) if weighted else nx.single_source_shortest_path_length(reverse, goal)
        for start, length in found.items():
            expected[start, column] = length
    return expected


# ----------------------------------------------------------------------------------------------
# Shortest distances


@pytest.fixture(params=["numpy", "scipy"])
def search(request, monkeypatch):
    """Small searches run in numpy, others in scipy: both must give the same answers."""
    numpy = request.param == "numpy"
    monkeypatch.setattr(qroute.mdp.exact, "SMALL_SEARCH", 1 << 40 if numpy else 0)
    monkeypatch.setattr(qroute.mdp.exact, "NUMPY_LEVEL_SECONDS", 0.0 if numpy else float("inf"))
    monkeypatch.setattr(qroute.mdp.exact, "SCIPY_ENTRY_SECONDS", 1.0 if numpy else 0.0)
    return request.param


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("weighted", [False, True], ids=["hops", "distances"])
def test_shortest_distances_match_networkx_with_islands_and_one_way_moves(seed, weighted, write_layout, search):
    layout = load_layout(write_layout(islands_yaml(seed, weighted)))
    assert layout.weighted == weighted
    goals = np.arange(layout.size)
    expected = networkx_distances(layout, goals, weighted)
    assert np.isinf(expected).any()  # the islands really make some pairs unreachable
    got = shortest_distances(layout, goals, hops=not weighted)
    assert got.shape == (layout.size, layout.size) and got.dtype == (np.float64 if weighted else np.float32)
    if weighted:
        np.testing.assert_allclose(got, expected, rtol=1e-12)
        assert np.array_equal(np.isinf(got), np.isinf(expected))
        # counting hops on the same layout ignores its distances
        assert np.array_equal(shortest_distances(layout, goals, hops=True), networkx_distances(layout, goals, False))
    else:
        assert np.array_equal(got, expected)


def test_shortest_distances_in_batches_report_progress_and_agree(monkeypatch, write_layout):
    monkeypatch.setattr(qroute.mdp.exact, "SMALL_SEARCH", 0)
    layout = load_layout(write_layout(islands_yaml(3, weighted=True)))
    goals = np.array([5, 0, 7, 2, 11, 3, 1])
    whole = shortest_distances(layout, goals)
    monkeypatch.setattr(qroute.mdp.exact, "SEARCH_BATCH", 2 * (layout.size + layout.move_count))  # two goals a batch
    reports = []
    batched = shortest_distances(layout, goals, progress=reports.append, phase="checking")
    assert np.array_equal(batched, whole)
    assert [(p.phase, p.done, p.total) for p in reports] == [("checking", 2, 7), ("checking", 4, 7), ("checking", 6, 7), ("checking", 7, 7)]


def test_breadth_first_bands_are_distances_from_a_far_location_of_each_island(write_layout, search):
    layout = load_layout(write_layout(islands_yaml(4, weighted=False)))
    bands = breadth_first_bands(layout)
    undirected = oracle_graph(layout).to_undirected()
    islands = list(nx.connected_components(undirected))
    assert len(islands) == 2
    for island in islands:
        roots = [s for s in island if bands[s] == 0]
        assert len(roots) == 1
        from_root = nx.single_source_shortest_path_length(undirected, roots[0])
        assert {s: bands[s] for s in island} == from_root
        # the root is as far from the island's first location as any location is (a double sweep)
        first = min(island)
        from_first = nx.single_source_shortest_path_length(undirected, first)
        assert from_first[roots[0]] == max(from_first.values())
    # every move stays within one band of where it started
    assert np.abs(bands[layout.targets] - bands[layout.sources]).max() <= 1


def test_scipy_is_imported_only_for_a_search_too_large_for_numpy():
    code = (
        "import sys, numpy as np; import qroute.cli, qroute.learning.training, qroute.checking.optimality, qroute.mdp.exact; "
        "seen = ['scipy' in sys.modules]; "
        "from qroute.layouts.layout import load_layout; layout = load_layout(sys.argv[1]); "
        "small = qroute.mdp.exact.shortest_distances(layout, np.arange(9)); seen.append('scipy' in sys.modules); "
        "qroute.mdp.exact.NUMPY_LEVEL_SECONDS = float('inf'); large = qroute.mdp.exact.shortest_distances(layout, np.arange(9)); "
        "print(*seen, 'scipy' in sys.modules, np.array_equal(small, large))"
    )
    out = subprocess.run([sys.executable, "-c", code, str(GUITAR)], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.split() == ["False", "False", "True", "True"]


def test_numpy_searches_give_up_for_scipy_past_their_budget(monkeypatch):
    layout = load_layout(LAYOUTS / "small-warehouse.yaml")
    goals = np.arange(layout.size)
    expected = networkx_distances(layout, goals, weighted=False)
    assert expected[np.isfinite(expected)].max() > 3
    monkeypatch.setattr(qroute.mdp.exact, "SCIPY_IMPORT_SECONDS", 3.5 * qroute.mdp.exact.NUMPY_LEVEL_SECONDS)
    monkeypatch.setattr(qroute.mdp.exact, "SCIPY_ENTRY_SECONDS", 0.0)
    monkeypatch.setattr(qroute.mdp.exact, "NUMPY_WORD_SECONDS", 0.0)
    monkeypatch.delitem(sys.modules, "scipy.sparse.csgraph", raising=False)
    assert qroute.mdp.exact._bit_set_hops(layout, goals, 3) is None  # as deep as scipy's cost allows: 3 levels
    assert qroute.mdp.exact._numpy_distances(layout, goals, unweighted=True) is None
    assert np.array_equal(qroute.mdp.exact._bit_set_hops(layout, goals, 1000), expected)
    assert np.array_equal(shortest_distances(layout, goals, hops=True), expected)
    monkeypatch.setattr(qroute.mdp.exact, "SMALL_SEARCH", 3 * layout.move_count * layout.size)  # three rounds
    assert qroute.mdp.exact._numpy_distances(layout, goals, unweighted=False) is None
    assert qroute.mdp.exact._numpy_bands(layout) is not None  # one column: many more levels fit


# ----------------------------------------------------------------------------------------------
# The check's report, against a walk of every greedy route


def walked_report(model: Model, worst: int = 5):
    """(pairs, optimal, worst_gap, worst_pairs) by walking each greedy route in Python (networkx lengths)."""
    layout = model.layout
    weighted = layout.weighted
    best = networkx_distances(layout, model.goals, weighted)
    pairs = optimal = 0
    gaps = []
    for column, goal in enumerate(model.goals):
        for start in range(layout.size):
            if start == goal or not np.isfinite(best[start, column]):
                continue
            pairs += 1
            at, length, seen = start, 0.0, set()
            while at != goal and at not in seen:
                seen.add(at)
                move = model.best_moves[at, column]
                if move < 0:
                    break
                length += float(layout.distances[move]) if weighted else 1.0
                at = int(layout.targets[move])
            gap = length - best[start, column] if at == goal else np.inf
            if gap <= 1e-6 * max(1.0, best[start, column]):
                optimal += 1
            else:
                gaps.append((-gap, start, column))
    gaps.sort()  # largest gap first, then by start, then by goal column
    worst_pairs = [(s, int(model.goals[c]), None if np.isinf(-g) else -g) for g, s, c in gaps[:worst]]
    largest = max((-g for g, _, _ in gaps), default=0.0)
    return pairs, optimal, None if np.isinf(largest) else largest, worst_pairs


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("weighted", [False, True], ids=["hops", "distances"])
@pytest.mark.parametrize("episodes", [1, 3, 8])
def test_check_report_of_under_trained_models_matches_a_walk_of_every_route(seed, weighted, episodes, write_layout):
    layout = load_layout(write_layout(islands_yaml(seed, weighted)))
    model = train(plan_training(layout, TrainingOptions(episodes=episodes)))
    report = check_model(model, worst=7)
    pairs, optimal, worst_gap, worst_pairs = walked_report(model, worst=7)
    assert report.pairs == pairs
    assert report.optimal == optimal
    assert report.unreachable == int(np.isinf(networkx_distances(layout, model.goals, weighted)).sum())
    assert report.worst_gap == (pytest.approx(worst_gap) if worst_gap is not None else None)
    assert [(s, g) for s, g, _ in report.worst_pairs] == [(s, g) for s, g, _ in worst_pairs]
    for (_, _, got), (_, _, want) in zip(report.worst_pairs, worst_pairs):
        assert got == (pytest.approx(want) if want is not None else None)


def test_check_of_a_trained_model_finds_every_pair_optimal_and_none_worst(write_layout):
    layout = load_layout(write_layout(islands_yaml(9, weighted=True)))
    model = train(plan_training(layout, TrainingOptions()))
    report = check_model(model)
    assert (report.pairs, report.optimal, report.worst_gap, report.worst_pairs) == (
        walked_report(model)[0],
        walked_report(model)[0],
        0.0,
        [],
    )


# ----------------------------------------------------------------------------------------------
# Progress of long phases


def test_progress_phases_of_planning_training_and_checking(monkeypatch):
    layout = load_layout(LAYOUTS / "small-warehouse.yaml")
    monkeypatch.setattr(qroute.mdp.exact, "SMALL_SEARCH", 0)  # (a small numpy search is too quick to report)
    monkeypatch.setattr(qroute.mdp.exact, "SEARCH_BATCH", 10 * (layout.size + layout.move_count))  # ten goals a batch
    reports = []
    plan = plan_training(layout, TrainingOptions(), progress=reports.append)
    planning = [(p.phase, p.done, p.total) for p in reports]
    assert planning == [("planning", d, layout.size) for d in (10, 20, 30, 40, layout.size)]
    reports.clear()
    monkeypatch.setattr(qroute.learning.training, "REPORT_SECONDS", 1e9)  # only the chunks' reports
    model = train(plan, progress=reports.append)
    assert {p.phase for p in reports} == {"training"}
    assert [p.done for p in reports] == [c["last"] for c in model.training["history"]]
    assert all(p.total == plan.budget and p.episode == p.done and p.budget == p.total for p in reports)
    assert reports[-1].chunk.last == model.training["episodes"]
    reports.clear()
    check_model(model, progress=reports.append)
    assert reports and {p.phase for p in reports} == {"checking"}
    assert (reports[-1].done, reports[-1].total) == (layout.size, layout.size)


def test_training_reports_between_chunks_too(monkeypatch):
    monkeypatch.setattr(qroute.learning.training, "REPORT_SECONDS", 0.0)  # every episode
    reports = []
    plan = plan_training(load_layout(GUITAR), TrainingOptions(episodes=30))
    model = train(plan, progress=reports.append)
    assert [p.done for p in reports] == list(range(1, 31))
    ends = {c["last"] for c in model.training["history"]}
    assert [p.chunk is not None for p in reports] == [e in ends for e in range(1, 31)]
    assert all(p.total == 30 and p.phase == "training" for p in reports)


def test_value_iteration_reports_its_sweeps_with_no_total(monkeypatch, write_layout):
    monkeypatch.setattr(qroute.mdp.exact, "SWEEPS_PER_REPORT", 3)
    layout = load_layout(GUITAR)
    reports = []
    model = train(plan_training(layout, TrainingOptions(method="value-iteration", slip=0.2)), progress=reports.append)
    sweeps = model.training["episodes"]
    assert sweeps > 6
    assert [(p.phase, p.done, p.total) for p in reports] == [("value-iteration", s, None) for s in range(3, sweeps, 3)]
    reports.clear()
    check_model(model, progress=reports.append)  # under slip the check solves the Bellman equations too
    phases = [p.phase for p in reports]
    assert phases[0] == "value-iteration" and phases[-1] == "checking"


def test_progress_phases_are_the_documented_ones():
    assert qroute.progress.PHASES == ("planning", "training", "value-iteration", "checking")
    env = train(plan_training(load_layout(GUITAR), TrainingOptions(goals=("L1",)))).environment
    assert bellman_values(env)[2] >= 1  # no callback: no call, and nothing else changes
