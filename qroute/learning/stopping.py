"""When a training without ``--episodes`` may stop early, and whether its routes arrive.

SARSA learns the value of the exploring policy it follows, so its TD errors never vanish (its
targets are sampled next actions): it stops instead once, for a goal, the greedy routes have kept
their lengths for ``stable_interval`` episodes and every start that the layout connects with the
goal reaches it along the greedy moves (the goal is then frozen, on its own, as Q-learning's goals
are). Lengths, not moves: between two equally long routes the noisy values keep flipping the
greedy move, which changes nothing a robot does.
Every training's routes are also measured at its end: ``looping_pairs`` says how many trained
pairs never arrive, which ``qroute train`` warns about.
"""

from __future__ import annotations

import numpy as np

from qroute.layouts.layout import Layout
from qroute.mdp.exact import shortest_distances
from qroute.model.trained import Model


def stable_interval(longest_route: int) -> int:
    """Episodes over which a goal's greedy policy must not change before SARSA may stop."""
    return max(10, 2 * longest_route)


def connected(layout: Layout, goals: np.ndarray, hops: np.ndarray | None) -> np.ndarray:
    """(N, G) bool: the starts that the layout connects with each goal (the goal itself included)."""
    if hops is None or hops.shape != (layout.size, len(goals)):
        hops = shortest_distances(layout, goals, hops=True)
    return np.isfinite(hops)


def route_lengths_now(model: Model) -> np.ndarray:
    """(N, G): the length of every greedy route, inf where it never arrives."""
    from qroute.checking.optimality import route_lengths

    return route_lengths(model)


def stable_and_arriving(lengths: np.ndarray, before: np.ndarray | None, reachable: np.ndarray) -> np.ndarray:
    """(G,) bool: the goals whose greedy routes all arrive (from every start connected with them)
    and have the lengths they had at the last check, ``before`` (None: no check yet)."""
    arrives = (np.isfinite(lengths) | ~reachable).all(axis=0)
    if before is None:
        return np.zeros(lengths.shape[1], dtype=bool)
    same = ((lengths == before) | ~reachable).all(axis=0)
    return arrives & same


def looping_pairs(model: Model, reachable: np.ndarray) -> int:
    """How many connected (start, goal) pairs, start != goal, have a greedy route that never arrives."""
    from qroute.checking.optimality import route_lengths

    return int(np.count_nonzero(~np.isfinite(route_lengths(model)) & reachable))
