"""Every learned route is a shortest route, checked against networkx as an independent oracle.

For every shipped layout (layouts/*.yaml, layouts/*.map) and for randomly generated layouts,
training with the defaults must give, for EVERY ordered (start, goal) pair the layout connects,
a route with exactly the shortest-path length networkx computes from the layout's moves.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from helpers import LAYOUTS

from qroute.checking.optimality import check_model
from qroute.errors import RouteError
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.routing.routes import plan_route, plan_routes

SHIPPED = sorted(LAYOUTS.glob("*.yaml")) + sorted(LAYOUTS.glob("*.map"))
LARGE = 300  # above this many locations, train and check a sample of goals
SAMPLED_GOALS = 20
SINGLE_ROUTE_SAMPLE = 200  # on large layouts, how many pairs also go through plan_route one by one


def oracle_graph(layout) -> nx.DiGraph:
    """The layout's moves as a networkx DiGraph, read straight from the CSR arrays."""
    graph = nx.DiGraph()
    graph.add_nodes_from(range(layout.size))
    for s in range(layout.size):
        for m in range(int(layout.indptr[s]), int(layout.indptr[s + 1])):
            graph.add_edge(s, int(layout.targets[m]), weight=float(layout.distances[m]))
    return graph


def distances_to(graph: nx.DiGraph, goal: int, weighted: bool) -> dict[int, float]:
    """Shortest-route length from every location that can reach ``goal``, to ``goal``."""
    reverse = graph.reverse(copy=False)
    if weighted:
        return nx.single_source_dijkstra_path_length(reverse, goal, weight="weight")
    return nx.single_source_shortest_path_length(reverse, goal)


def assert_valid_route(graph, stops, start, goal):
    assert stops[0] == start and stops[-1] == goal
    assert len(set(stops)) == len(stops), f"route {stops} visits a location twice"
    for a, b in zip(stops, stops[1:]):
        assert graph.has_edge(a, b), f"route {stops} makes a move {a}->{b} the layout does not allow"


def route_length(graph, stops, weighted: bool) -> float:
    if not weighted:
        return len(stops) - 1
    return sum(graph[a][b]["weight"] for a, b in zip(stops, stops[1:]))


def check_every_pair(model, goals: list[int], single_route_sample: int | None = None, seed: int = 0) -> int:
    """Assert every reachable (start, goal) pair's learned route is shortest; return pairs checked."""
    layout = model.layout
    graph = oracle_graph(layout)
    weighted = layout.weighted
    rng = np.random.default_rng(seed)
    checked = 0
    for goal in goals:
        dist = distances_to(graph, goal, weighted)
        starts = [s for s in range(layout.size) if s != goal and s in dist]
        if single_route_sample is None:
            routes = [plan_route(model, s, goal) for s in starts]
        else:
            routes = plan_routes(model, [(s, goal) for s in starts])
        for start, found in zip(starts, routes):
            assert not isinstance(found, Exception), f"{layout.names[start]} -> {layout.names[goal]}: {found}"
            stops = list(found.stops)
            assert_valid_route(graph, stops, start, goal)
            length = route_length(graph, stops, weighted)
            names = " -> ".join(layout.names[s] for s in stops)
            if weighted:
                assert length == pytest.approx(dist[start], rel=1e-9), f"{names} is {length}, shortest is {dist[start]}"
            else:
                assert found.hops == length == dist[start], f"{names} has {found.hops} hops, shortest is {dist[start]}"
            checked += 1
        if single_route_sample is not None and starts:
            for i in rng.choice(len(starts), size=min(len(starts), single_route_sample // max(1, len(goals))), replace=False):
                single = plan_route(model, starts[i], goal)
                assert single.stops == routes[i].stops
        # a start the layout cannot connect to the goal is refused, never routed (a sample of them)
        cut_off = [s for s in range(layout.size) if s not in dist]
        for start in cut_off if len(cut_off) <= 20 else rng.choice(cut_off, size=20, replace=False).tolist():
            with pytest.raises(RouteError, match=r"^no route from "):
                plan_route(model, start, goal)
    return checked


# ----------------------------------------------------------------------------------------------
# Shipped layouts


def test_there_are_shipped_layouts():
    assert SHIPPED, "no layouts/*.yaml or layouts/*.map found"
    assert LAYOUTS / "guitar.yaml" in SHIPPED


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_layout_every_route_is_shortest(path):
    layout = load_layout(path)
    goals = None
    if layout.size > LARGE:
        rng = np.random.default_rng(12345)
        goals = tuple(layout.names[i] for i in sorted(rng.choice(layout.size, size=SAMPLED_GOALS, replace=False)))
    # Under slip a greedy route may rightly avoid the shortest one; judge the deterministic routes.
    # Without a living penalty (FrozenLake) only a discount below 1 prefers shorter routes.
    gamma = 0.9 if layout.rewards["living_penalty"] == 0 else None
    options = TrainingOptions(goals=goals, slip=0.0 if layout.slip else None, gamma=gamma)
    model = train(plan_training(layout, options))
    goal_ids = [int(g) for g in model.goals]
    # every location is a goal, but a hazard, which is never a destination
    assert len(goal_ids) == (layout.size - len(layout.hazards) if goals is None else SAMPLED_GOALS)
    sample = SINGLE_ROUTE_SAMPLE if layout.size > LARGE else None
    checked = check_every_pair(model, goal_ids, single_route_sample=sample)
    assert checked > 0
    quality = check_model(model)
    assert quality.optimal == quality.pairs == checked


def test_guitar_all_72_pairs_are_shortest():
    layout = load_layout(LAYOUTS / "guitar.yaml")
    model = train(plan_training(layout, TrainingOptions()))
    assert check_every_pair(model, list(range(layout.size))) == 72


# ----------------------------------------------------------------------------------------------
# Random layouts


def random_layout_yaml(seed: int, sizes: tuple[int, int] = (20, 60), corridor: bool = False, weighted: bool = False) -> tuple[str, int]:
    """A connected layout: a random spanning tree of two-way moves, some extra two-way moves, and
    a few one-way moves, written as YAML. ``corridor``: each new location hangs off one of the
    last two, so routes get long. ``weighted``: every move gets a distance. Returns the YAML text
    and the location count."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(sizes[0], sizes[1] + 1))
    names = [f"P{i:03d}" for i in rng.permutation(n)]  # file order differs from tree order
    two_way: set[frozenset] = set()
    order = rng.permutation(n)
    for k in range(1, n):
        parent = rng.integers(max(0, k - 2), k) if corridor else rng.integers(0, k)
        two_way.add(frozenset((int(order[k]), int(order[parent]))))

    def some_pair() -> tuple[int, int]:
        if corridor:  # short cuts only between near neighbours along the corridor
            i = int(rng.integers(0, n - 3))
            return int(order[i]), int(order[i + int(rng.integers(2, 4))])
        a, b = (int(x) for x in rng.choice(n, size=2, replace=False))
        return a, b

    for _ in range(int(rng.integers(0, n // 2 + 1))):
        two_way.add(frozenset(some_pair()))
    one_way: set[tuple[int, int]] = set()
    for _ in range(int(rng.integers(1, 6))):
        a, b = some_pair()
        if rng.random() < 0.5:
            a, b = b, a
        if frozenset((a, b)) not in two_way:
            one_way.add((a, b))

    def neighbours(targets: list[int]) -> str:
        if weighted:
            return "{" + ", ".join(f"{names[b]}: {float(rng.choice([0.5, 1, 1.5, 2, 3, 7.25]))}" for b in targets) + "}"
        return "[" + ", ".join(names[b] for b in targets) + "]"

    adjacency: dict[int, list[int]] = {}
    for pair in two_way:
        a, b = sorted(pair)
        adjacency.setdefault(a, []).append(b)
    lines = [f"name: random-{seed}", f"locations: [{', '.join(names)}]", "adjacency:"]
    lines += [f"  {names[a]}: {neighbours(sorted(bs))}" for a, bs in sorted(adjacency.items())]
    if one_way:
        lines.append("one_way:")
        by_origin: dict[int, list[int]] = {}
        for a, b in sorted(one_way):
            by_origin.setdefault(a, []).append(b)
        lines += [f"  {names[a]}: {neighbours(bs)}" for a, bs in sorted(by_origin.items())]
    return "\n".join(lines) + "\n", n


RANDOM_SEEDS = list(range(30))


@pytest.mark.parametrize("seed", RANDOM_SEEDS)
def test_random_layout_every_route_is_shortest(seed, write_layout):
    text, n = random_layout_yaml(seed)
    layout = load_layout(write_layout(text, name=f"random-{seed}.yaml"))
    assert layout.size == n
    graph = oracle_graph(layout)
    assert nx.is_strongly_connected(graph)
    model = train(plan_training(layout, TrainingOptions()))
    assert check_every_pair(model, list(range(n))) == n * (n - 1)


def random_grid_yaml(seed: int) -> str:
    """A random grid of 6-12 x 6-12 cells, ~20% shelving, a few one-way cells."""
    rng = np.random.default_rng(1000 + seed)
    h, w = (int(x) for x in rng.integers(6, 13, size=2))
    cells = rng.choice(np.array(list(".#><^v")), size=(h, w), p=[0.74, 0.2, 0.015, 0.015, 0.015, 0.015])
    rows = ["".join(r) for r in cells]
    return "grid: |\n" + "".join(f"  {r}\n" for r in rows)


@pytest.mark.parametrize("seed", range(6))
def test_random_grid_every_reachable_route_is_shortest(seed, write_layout):
    layout = load_layout(write_layout(random_grid_yaml(seed), name=f"grid-{seed}.yaml"))
    if layout.size < 2:
        pytest.skip("grid drew fewer than two floor cells")
    model = train(plan_training(layout, TrainingOptions()))
    assert check_every_pair(model, list(range(layout.size))) > 0


@pytest.mark.parametrize("seed", range(4))
def test_random_long_corridor_layout_every_route_is_shortest(seed, write_layout):
    # Routes longer than destination-bonus values can tell apart at gamma 0.75 (60 hops):
    # the default rewards must switch to living-penalty, and every route must still be shortest.
    text, n = random_layout_yaml(100 + seed, sizes=(90, 130), corridor=True)
    layout = load_layout(write_layout(text, name=f"corridor-{seed}.yaml"))
    assert nx.is_strongly_connected(oracle_graph(layout))
    plan = plan_training(layout, TrainingOptions())
    model = train(plan)
    assert plan.longest_route > 60
    assert model.rewards.scheme == "living-penalty"
    assert check_every_pair(model, list(range(n))) == n * (n - 1)


@pytest.mark.parametrize("seed", range(6))
def test_random_weighted_layout_every_route_is_shortest_by_distance(seed, write_layout):
    text, n = random_layout_yaml(200 + seed, weighted=True)
    layout = load_layout(write_layout(text, name=f"weighted-{seed}.yaml"))
    assert layout.weighted
    assert nx.is_strongly_connected(oracle_graph(layout))
    model = train(plan_training(layout, TrainingOptions()))
    assert model.rewards.scheme == "living-penalty"
    assert check_every_pair(model, list(range(n))) == n * (n - 1)


# ----------------------------------------------------------------------------------------------
# Band-by-band sweeps (used by large trainings), forced on small layouts


@pytest.fixture
def banded(monkeypatch):
    """Make every training large enough for band-by-band (Gauss-Seidel) sweeps."""
    import qroute.learning.training

    monkeypatch.setattr(qroute.learning.training, "BAND_VALUES", 1)
    return qroute.learning.training.sweep_orders


@pytest.mark.parametrize("seed", range(8))
def test_banded_sweeps_random_layout_every_route_is_shortest(seed, write_layout, banded):
    text, n = random_layout_yaml(300 + seed)
    layout = load_layout(write_layout(text, name=f"banded-{seed}.yaml"))
    assert len(banded(layout, n)[0]) > 1  # the banded path is really taken
    model = train(plan_training(layout, TrainingOptions()))
    assert check_every_pair(model, list(range(n))) == n * (n - 1)


@pytest.mark.parametrize("seed", range(3))
def test_banded_sweeps_random_grid_every_reachable_route_is_shortest(seed, write_layout, banded):
    layout = load_layout(write_layout(random_grid_yaml(seed), name=f"banded-grid-{seed}.yaml"))
    assert len(banded(layout, layout.size)) == 2 and len(banded(layout, layout.size)[0]) > 1
    model = train(plan_training(layout, TrainingOptions()))
    assert check_every_pair(model, list(range(layout.size))) > 0


@pytest.mark.parametrize(
    "options", [dict(), dict(rewards="living-penalty"), dict(epsilon=0.5)], ids=["default", "living-penalty", "epsilon-0.5"]
)
def test_banded_sweeps_small_warehouse(options, banded):
    path = LAYOUTS / "small-warehouse.yaml"
    if not path.exists():
        pytest.skip("layouts/small-warehouse.yaml is not shipped")
    layout = load_layout(path)
    model = train(plan_training(layout, TrainingOptions(**options)))
    assert check_every_pair(model, list(range(layout.size))) == layout.size * (layout.size - 1)
