"""Exact answers, for judging what was learned: shortest routes and Bellman values.

These are the independent yardsticks that ``train``'s summary and ``qroute check`` compare the
learned policy with. They are planning algorithms, not learning: they read the layout's moves.
"""

from __future__ import annotations

import numpy as np

from qroute.environment import Environment
from qroute.layout import Layout


def shortest_distances(layout: Layout, goals: np.ndarray, hops: bool = False) -> np.ndarray:
    """Length of the shortest route from every location to every goal, (N, G); inf if none.

    ``hops`` counts moves; otherwise moves count their distances. Hops: breadth-first search from
    all goals at once. Distances: synchronous Bellman-Ford, as many rounds as the longest route.
    """
    goals = np.asarray(goals, dtype=np.int64)
    table = layout.move_table
    columns = np.arange(len(goals))
    dist = np.full((layout.size, len(goals)), np.inf)
    dist[goals, columns] = 0.0
    if hops or not layout.weighted:
        reached = np.zeros(dist.shape, dtype=bool)
        reached[goals, columns] = True
        frontier = reached.copy()
        level = 0
        while frontier.any():
            level += 1
            frontier = table.reduce(frontier[layout.targets], np.logical_or, False)
            frontier &= ~reached
            reached |= frontier
            dist[frontier] = level
        return dist
    for _ in range(layout.size):
        via = dist[layout.targets] + layout.distances[:, None]
        new = np.minimum(dist, table.reduce(via, np.minimum, np.inf))
        if np.array_equal(new, dist):
            break
        dist = new
    return dist


def longest_route(layout: Layout, goals: np.ndarray) -> int:
    """The most moves any shortest route to one of ``goals`` takes (0 if none is reachable)."""
    dist = shortest_distances(layout, goals, hops=True)
    finite = dist[np.isfinite(dist)]
    return int(finite.max()) if finite.size else 0


def bellman_values(env: Environment, tolerance: float = 1e-9, max_sweeps: int = 1_000_000) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve the Bellman optimality equation under the environment's slip model.

    Q(s,a) = sum_s' P(s'|s,a) [R(s,a,s') + gamma V(s')], V(s) = max_a Q(s,a), by value iteration
    in float64 until no value moves more than ``tolerance`` (relative to the largest value).
    Returns Q (M, G), the stay values (G,) and the sweeps taken.
    """
    layout = env.layout
    m, g = layout.move_count, env.goal_count
    q = np.zeros((m, g))
    q_stay = np.zeros(g)
    degrees = env.moves.degrees[env.sources].astype(np.float64)
    slip = env.slip
    all_moves = np.arange(m)
    # Under the living penalty, a location that cannot reach the goal would sink forever at gamma 1.
    unreachable = ~np.isfinite(shortest_distances(layout, env.goals, hops=True)) if env.rewards.terminal else None
    for sweep in range(1, max_sweeps + 1):
        v = env.values(q, q_stay)
        if unreachable is not None:
            v[unreachable] = env.stuck_value
        made = env.td_targets(all_moves, v[layout.targets]).astype(np.float64)
        if slip > 0:
            per_location = env.moves.total(made)
            others = (per_location[env.sources] - made) / np.maximum(degrees - 1, 1)[:, None]
            slips = (degrees > 1)[:, None]
            new_q = np.where(slips, (1 - slip) * made + slip * others, made)
        else:
            new_q = made
        new_stay = q_stay if env.rewards.terminal else env.goal_bonus + env.rewards.gamma * v[env.goals, np.arange(g)]
        change = max(np.abs(new_q - q).max(initial=0.0), np.abs(new_stay - q_stay).max(initial=0.0))
        scale = max(1.0, np.abs(new_q).max(initial=0.0))
        q, q_stay = new_q, new_stay
        if change <= tolerance * scale:
            break
    return q, q_stay, sweep
