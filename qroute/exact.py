"""Exact answers, for judging what was learned: shortest routes and Bellman values.

These are the independent yardsticks that ``train``'s summary and ``qroute check`` compare the
learned policy with. They are planning algorithms, not learning: they read the layout's moves.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from qroute.environment import Environment
from qroute.layout import Layout
from qroute.progress import SWEEPS_PER_REPORT, Progress


def shortest_distances(layout: Layout, goals: np.ndarray, hops: bool = False,
                       progress: Callable[[Progress], None] | None = None, phase: str = "planning") -> np.ndarray:
    """Length of the shortest route from every location to every goal, (N, G); inf if none.

    ``hops`` counts moves; otherwise moves count their distances. Breadth-first search (hops) or
    Dijkstra (distances) from each goal over the reversed moves, in C (scipy.sparse.csgraph).
    ``progress`` hears of each batch of goals searched, when there is more than one (``phase``).
    """
    goals = np.asarray(goals, dtype=np.int64)
    n, g = layout.size, len(goals)
    if g == 0:
        return np.full((n, 0), np.inf)
    unweighted = hops or not layout.weighted
    reverse = reversed_moves(layout, unweighted)
    from scipy.sparse.csgraph import dijkstra

    # Batches of about a million (location, goal) entries, so that progress can be shown between.
    batch = max(1, SEARCH_BATCH // max(1, n + layout.move_count))
    if batch >= g:
        found = dijkstra(reverse, directed=True, unweighted=unweighted, indices=goals)
        return np.ascontiguousarray(found.reshape(g, n).T)
    dist = np.empty((n, g))
    for first in range(0, g, batch):
        chunk = goals[first:first + batch]
        dist[:, first:first + len(chunk)] = dijkstra(reverse, directed=True, unweighted=unweighted, indices=chunk).reshape(len(chunk), n).T
        if progress:
            progress(Progress(first + len(chunk), g, phase=phase))
    return dist


SEARCH_BATCH = 1 << 22  # locations plus moves searched between two progress calls


def reversed_moves(layout: Layout, unweighted: bool = True):
    """The layout's moves turned around (target -> source) as a scipy CSR matrix (N, N): a search
    from a goal over it finds the routes that lead to the goal."""
    from scipy.sparse import csr_matrix

    n = layout.size
    weights = np.ones(layout.move_count) if unweighted else np.asarray(layout.distances, dtype=np.float64)
    # a layout has at most one move per ordered pair, so no entries are summed
    return csr_matrix((weights, (layout.targets, layout.sources)), shape=(n, n))


def breadth_first_bands(layout: Layout) -> np.ndarray:
    """Each location's breadth-first distance in moves (taken both ways) from a far location of its
    island: the location farthest from the island's first location (a double sweep), (N,) float64."""
    from scipy.sparse.csgraph import connected_components, dijkstra

    graph = reversed_moves(layout)
    islands, label = connected_components(graph, directed=False)
    # One search from a root in every island: each location's distance to the nearest root is the
    # distance to its own island's root, since the other roots cannot be reached.
    roots = np.unique(label, return_index=True)[1]
    for _ in range(2):
        hops = dijkstra(graph, directed=False, unweighted=True, indices=roots, min_only=True)
        by_island = np.lexsort((-hops, label))  # each island's farthest location first
        roots = by_island[np.unique(label[by_island], return_index=True)[1]]
    return hops


def expected_move_values(env: Environment, v: np.ndarray) -> np.ndarray:
    """E[R + gamma V(s')] of choosing each move, for every goal, under the slip model: (M, G) float64.

    With slip P the chosen move is made with probability 1 - P, and each of the location's other
    moves with probability P / (degree - 1); a location with one move always makes it.
    """
    layout = env.layout
    made = env.td_targets(np.arange(layout.move_count), v[layout.targets].astype(np.float64))
    if env.slip <= 0:
        return made
    degrees = env.moves.degrees[env.sources].astype(np.float64)
    others = (env.moves.total(made)[env.sources] - made) / np.maximum(degrees - 1, 1)[:, None]
    return np.where((degrees > 1)[:, None], (1 - env.slip) * made + env.slip * others, made)


def _reachable(env: Environment) -> np.ndarray:
    return np.isfinite(shortest_distances(env.layout, env.goals, hops=True))


def bellman_values(env: Environment, tolerance: float = 1e-9, max_sweeps: int = 1_000_000,
                   progress: Callable[[Progress], None] | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve the Bellman optimality equation under the environment's slip model.

    Q(s,a) = sum_s' P(s'|s,a) [R(s,a,s') + gamma V(s')], V(s) = max_a Q(s,a), by value iteration
    in float64 until no value moves more than ``tolerance`` (relative to the largest value).
    Returns Q (M, G), the stay values (G,) and the sweeps taken. ``progress`` hears of every
    ``SWEEPS_PER_REPORT`` sweeps (phase "value-iteration", total None).
    """
    g = env.goal_count
    q = np.zeros((env.layout.move_count, g))
    q_stay = np.zeros(g)
    # Under the living penalty, a location that cannot reach the goal would sink forever at gamma 1.
    unreachable = ~_reachable(env) if env.rewards.terminal else None
    sweep = 0
    for sweep in range(1, max_sweeps + 1):
        v = env.values(q, q_stay)
        if unreachable is not None:
            v[unreachable] = env.stuck_value
        new_q = expected_move_values(env, v)
        new_stay = q_stay if env.rewards.terminal else env.goal_bonus + env.rewards.gamma * v[env.goals, np.arange(g)]
        change = max(np.abs(new_q - q).max(initial=0.0), np.abs(new_stay - q_stay).max(initial=0.0))
        scale = max(1.0, np.abs(new_q).max(initial=0.0))
        q, q_stay = new_q, new_stay
        if change <= tolerance * scale:
            break
        if progress and sweep % SWEEPS_PER_REPORT == 0:
            progress(Progress(sweep, None, phase="value-iteration"))
    return q, q_stay, sweep


STAY = -1  # in a policy: stay put (at the destination under destination-bonus rewards, or stuck)


def policy_values(env: Environment, policy: np.ndarray, tolerance: float = 1e-10, max_sweeps: int = 1_000_000,
                  progress: Callable[[Progress], None] | None = None) -> np.ndarray:
    """The exact value of following ``policy`` ((N, G) move ids, or STAY) from every location, (N, G).

    Iterative policy evaluation in float64 under the slip model. Under the living penalty, a
    location from which the policy can never arrive gets the environment's floor value, far below
    any value a route can have. (With slip, every location the layout connects to the goal arrives
    in the end, since each of its moves has a chance; without, the policy's own path decides.)
    """
    layout = env.layout
    n, g = layout.size, env.goal_count
    columns = np.arange(g)
    v = np.zeros((n, g))
    stays = policy == STAY
    moves = np.where(stays, 0, policy)
    at_goal = (env.goals, columns)
    floor = float(env.stuck_value)
    never = ~(_reachable(env) if env.slip > 0 else _policy_arrives(env, policy)) if env.rewards.terminal else None
    for sweep in range(1, max_sweeps + 1):
        q = expected_move_values(env, v) if layout.move_count else np.zeros((0, g))
        new = q[moves, columns] if layout.move_count else np.zeros((n, g))
        if env.rewards.terminal:
            new[stays | never] = floor
            new[at_goal] = 0.0
        else:
            stay_value = np.zeros((n, g))
            stay_value[at_goal] = env.goal_bonus
            new[stays] = (stay_value + env.rewards.gamma * v)[stays]
        change = np.abs(new - v).max(initial=0.0)
        v = new
        if change <= tolerance * max(1.0, np.abs(v).max(initial=0.0)):
            break
        if progress and sweep % SWEEPS_PER_REPORT == 0:
            progress(Progress(sweep, None, phase="value-iteration"))
    return v


def _policy_arrives(env: Environment, policy: np.ndarray) -> np.ndarray:
    """Without slip: which locations the policy's own path takes to the goal, (N, G) bool."""
    layout = env.layout
    n, g = layout.size, env.goal_count
    columns = np.arange(g)
    nxt = np.append(layout.targets, -1)[policy].astype(np.int64)  # STAY (-1) reads the -1 at the end
    nxt[env.goals, columns] = env.goals
    arrived = np.zeros((n, g), dtype=bool)
    arrived[env.goals, columns] = True
    pointer = np.where(nxt >= 0, nxt, np.arange(n)[:, None])
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        arrived = arrived | arrived[pointer, columns]
        pointer = pointer[pointer, columns]
    return arrived
