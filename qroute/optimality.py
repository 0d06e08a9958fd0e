"""How good the learned routes are, measured against the exact answers of ``qroute.exact``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qroute.exact import shortest_distances
from qroute.model import Model


@dataclass(frozen=True)
class RouteQuality:
    pairs: int            # ordered (start, goal) pairs with start != goal that the layout connects
    optimal: int          # of those, how many the greedy policy routes along a shortest route
    unreachable: int      # ordered pairs with no route at all

    @property
    def fraction(self) -> float:
        return self.optimal / self.pairs if self.pairs else 1.0


def shortest_route_quality(model: Model) -> RouteQuality:
    """Count the trained pairs whose greedy route is a shortest route (hops, or distance).

    A route is shortest exactly when every move on it goes down the shortest-route distance by that
    move's length. Checked for all pairs at once: each location's first move, then pointer doubling
    along the policy, log2(N) rounds of whole-array gathers rather than a walk per pair.
    """
    layout = model.layout
    goals = model.goals
    g = len(goals)
    dist = shortest_distances(layout, goals, hops=not layout.weighted)
    columns = np.arange(g)
    best = model.best_moves
    nxt = model.next_hops
    move_length = np.ones(layout.move_count) if not layout.weighted else layout.distances
    length = np.append(move_length, np.inf)[best]  # best == -1 (no move) reads the inf at the end
    safe_next = np.maximum(nxt, 0)
    tolerance = 1e-9 * np.maximum(1.0, np.abs(dist))
    with np.errstate(invalid="ignore"):  # inf - inf where a pair has no route: not tight, as wanted
        tight = (nxt >= 0) & (np.abs(dist[safe_next, columns] + length - dist) <= tolerance)
    at_goal = np.zeros_like(tight)
    at_goal[goals, columns] = True
    ok = tight | at_goal
    pointer = np.where(nxt >= 0, nxt, goals[None, :].repeat(layout.size, axis=0))
    rounds = max(1, int(np.ceil(np.log2(max(layout.size, 2)))))
    for _ in range(rounds):
        ok = ok & ok[pointer, columns]
        pointer = pointer[pointer, columns]
    reachable = np.isfinite(dist) & ~at_goal
    return RouteQuality(int(reachable.sum()), int((ok & reachable).sum()), int((~np.isfinite(dist)).sum()))
