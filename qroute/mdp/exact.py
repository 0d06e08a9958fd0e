"""Exact answers, for judging what was learned: shortest routes and Bellman values.

These are the independent yardsticks that ``train``'s summary and ``qroute check`` compare the
learned policy with. They are planning algorithms, not learning: they read the layout's moves.
"""

from __future__ import annotations

import sys
from typing import Callable

import numpy as np

from qroute.mdp.environment import Environment
from qroute.layouts.layout import Layout
from qroute.progress import SWEEPS_PER_REPORT, ProgressReport


def shortest_distances(layout: Layout, goals: np.ndarray, hops: bool = False,
                       progress: Callable[[ProgressReport], None] | None = None, phase: str = "planning") -> np.ndarray:
    """Length of the shortest route from every location to every goal, (N, G); inf if none.
    float32 when counting hops (exact for routes of up to 2**24 moves), else float64.

    ``hops`` counts moves; otherwise moves count their distances. Dijkstra's search from each goal
    over the reversed moves (unit lengths when counting hops), in C (scipy.sparse.csgraph), unless
    numpy is quicker: counting hops, a breadth-first search of all goals at once in bit sets while
    its levels cost less than scipy would (``_numpy_distances``); with distances, small searches
    (``SMALL_SEARCH``). ``progress`` hears of each batch of goals that scipy searched (``phase``).
    """
    goals = np.asarray(goals, dtype=np.int64)
    n, g = layout.size, len(goals)
    unweighted = hops or not layout.weighted
    dtype = HOPS_DTYPE if unweighted else np.float64
    if g == 0:
        return np.full((n, 0), np.inf, dtype)
    small = _numpy_distances(layout, goals, unweighted)
    if small is not None:
        return small
    reverse = reversed_moves(layout, unweighted)
    from scipy.sparse.csgraph import dijkstra

    # Each batch searches about SEARCH_BATCH locations and moves, so that progress can be shown between.
    batch = max(1, SEARCH_BATCH // max(1, n + layout.move_count))
    dist = np.empty((n, g), dtype)
    for first in range(0, g, batch):
        chunk = goals[first:first + batch]
        dist[:, first:first + len(chunk)] = dijkstra(reverse, directed=True, unweighted=unweighted, indices=chunk).reshape(len(chunk), n).T
        if progress:
            progress(ProgressReport(first + len(chunk), g, phase=phase))
    return dist


HOPS_DTYPE = np.float32
SEARCH_BATCH = 1 << 22  # locations plus moves searched between two progress calls
# A small search is quicker in numpy than importing scipy (a quarter of a second or more): searches
# that stay below this many moves x goals x rounds are done in numpy (Bellman-Ford rounds).
SMALL_SEARCH = 1 << 26
# Costs, in seconds, that decide between a numpy breadth-first search of all goals at once (bit
# sets, 64 goals a word) and scipy's search goal by goal; measured on the project machine.
NUMPY_WORD_SECONDS = 4e-9        # per location or move, per 64 goals, per level
NUMPY_LEVEL_SECONDS = 5e-5       # per level: the numpy calls themselves
SCIPY_ENTRY_SECONDS = 1.6e-8     # per location or move, per goal
SCIPY_IMPORT_SECONDS = 0.3


def _numpy_distances(layout: Layout, goals: np.ndarray, unweighted: bool) -> np.ndarray | None:
    """``shortest_distances`` in numpy, for every goal at once, when that is quicker than scipy;
    None when it gives up (it never spends more than scipy would, so at worst it doubles that)."""
    if unweighted:
        searched = layout.size + layout.move_count
        scipy_seconds = len(goals) * searched * SCIPY_ENTRY_SECONDS
        if "scipy.sparse.csgraph" not in sys.modules:
            scipy_seconds += SCIPY_IMPORT_SECONDS
        per_level = searched * -(-len(goals) // 64) * NUMPY_WORD_SECONDS + NUMPY_LEVEL_SECONDS
        return _bit_set_hops(layout, goals, int(scipy_seconds / per_level))
    table = layout.move_table
    n, g = layout.size, len(goals)
    per_round = max(1, layout.move_count * g)
    dist = np.full((n, g), np.inf)
    dist[goals, np.arange(g)] = 0.0
    for rounds in range(1, n + 1):
        if rounds * per_round > SMALL_SEARCH:
            return None
        via = dist[layout.targets] + layout.distances[:, None]
        new = np.minimum(dist, table.reduce(via, np.minimum, np.inf))
        if np.array_equal(new, dist):
            break
        dist = new
    return dist


def _bit_set_hops(layout: Layout, goals: np.ndarray, max_levels: int) -> np.ndarray | None:
    """Breadth-first search from all goals at once over the reversed moves, 64 goals to a uint64
    word: level k reaches the locations with a move to one reached at level k - 1. Each location's
    level is kept in binary, one bit set per bit of the level, and unpacked at the end. None when
    the search has more than ``max_levels`` levels."""
    n, g = layout.size, len(goals)
    words = -(-g // 64)
    table = layout.move_table
    columns = np.arange(g)
    frontier = np.zeros((n, words), np.uint64)
    np.bitwise_or.at(frontier, (goals, columns // 64), np.left_shift(np.uint64(1), (columns % 64).astype(np.uint64)))
    reached = frontier.copy()
    level_bits: list[np.ndarray] = []
    level = 0
    while True:
        level += 1
        if level > max_levels:
            return None
        frontier = table.reduce(frontier[layout.targets], np.bitwise_or, np.uint64(0))
        frontier &= ~reached
        if not frontier.any():
            break
        reached |= frontier
        for bit in range(level.bit_length()):
            if level >> bit & 1:
                if bit == len(level_bits):
                    level_bits.append(np.zeros((n, words), np.uint64))
                level_bits[bit] |= frontier
    dtype = np.uint8 if len(level_bits) <= 8 else np.uint16 if len(level_bits) <= 16 else np.uint32
    hops = np.zeros((n, g), dtype)
    for bit, plane in enumerate(level_bits):
        ones = _unpacked(plane, g).astype(dtype, copy=False)
        np.left_shift(ones, bit, out=ones)
        hops |= ones
    dist = np.empty((n, g), HOPS_DTYPE)
    np.copyto(dist, hops)
    dist[_unpacked(reached, g) == 0] = np.inf
    return dist


def _unpacked(words: np.ndarray, count: int) -> np.ndarray:
    """(N, W) uint64 bit sets as (N, count) uint8 zeros and ones, bit j of word k at column 64k + j."""
    return np.unpackbits(words.astype("<u8", copy=False).view(np.uint8), axis=1, bitorder="little", count=count)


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
    small = _numpy_bands(layout)
    if small is not None:
        return small
    from scipy.sparse.csgraph import connected_components, dijkstra

    graph = reversed_moves(layout)
    islands, label = connected_components(graph, directed=False)
    # One search from a root in every island: each location's distance to the nearest root is the
    # distance to its own island's root, since the other roots cannot be reached.
    roots = np.unique(label, return_index=True)[1]
    for _ in range(2):
        hops = dijkstra(graph, directed=False, unweighted=True, indices=roots, min_only=True)
        roots = _farthest_of_each_island(hops, label)
    return hops


def _farthest_of_each_island(hops: np.ndarray, label: np.ndarray) -> np.ndarray:
    by_island = np.lexsort((-hops, label))  # each island's farthest location first (lowest index on a tie)
    return by_island[np.unique(label[by_island], return_index=True)[1]]


def _numpy_bands(layout: Layout) -> np.ndarray | None:
    """``breadth_first_bands`` for small layouts, in numpy; None once it passes ``SMALL_SEARCH``."""
    n = layout.size
    sources, targets = layout.sources, layout.targets
    per_level = max(1, layout.move_count)
    work = 0

    def levels_from(roots: np.ndarray) -> np.ndarray | None:
        nonlocal work
        hops = np.full(n, np.inf)
        hops[roots] = 0.0
        frontier = np.zeros(n, dtype=bool)
        frontier[roots] = True
        level = 0
        while frontier.any():
            level += 1
            work += per_level
            if work > SMALL_SEARCH:
                return None
            step = np.zeros(n, dtype=bool)
            step[targets[frontier[sources]]] = True
            step[sources[frontier[targets]]] = True
            frontier = step & np.isinf(hops)
            hops[frontier] = level
        return hops

    # islands: search from the first location not reached yet until every location is
    label = np.full(n, -1, dtype=np.int64)
    hops = np.full(n, np.inf)
    while (label < 0).any():
        first = int(np.argmax(label < 0))
        found = levels_from(np.array([first]))
        if found is None:
            return None
        island = np.isfinite(found)
        label[island] = first
        hops[island] = found[island]
    return levels_from(_farthest_of_each_island(hops, label))


def expected_move_values(env: Environment, v: np.ndarray) -> np.ndarray:
    """E[R + gamma V(s')] of choosing each move, for every goal, under the slip model: (M, G) float64.

    With slip P the chosen move is made with probability 1 - P, and each of the location's other
    moves with probability P / (degree - 1); a location with one move always makes it. With
    ``slip_to: sides``, each perpendicular heading with P / 2 (as ``Environment.executed``).
    """
    layout = env.layout
    made = env.td_targets(np.arange(layout.move_count), v[layout.targets].astype(np.float64))
    if env.slip <= 0:
        return made
    if env.layout.slip_to == "sides":
        moves = np.arange(layout.move_count)
        sideways = made[env.side_moves(moves, env.sources, True)] + made[env.side_moves(moves, env.sources, False)]
        return (1 - env.slip) * made + (env.slip / 2) * sideways
    degrees = env.moves.degrees[env.sources].astype(np.float64)
    others = (env.moves.total(made)[env.sources] - made) / np.maximum(degrees - 1, 1)[:, None]
    return np.where((degrees > 1)[:, None], (1 - env.slip) * made + env.slip * others, made)


def _reachable(env: Environment) -> np.ndarray:
    return np.isfinite(shortest_distances(env.layout, env.goals, hops=True))


def bellman_values(env: Environment, tolerance: float = 1e-9, max_sweeps: int = 1_000_000,
                   progress: Callable[[ProgressReport], None] | None = None) -> tuple[np.ndarray, np.ndarray, int]:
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
    if unreachable is not None:
        unreachable[env.hazards] = False  # terminal: worth 0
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
            progress(ProgressReport(sweep, None, phase="value-iteration"))
    return q, q_stay, sweep


STAY = -1  # in a policy: stay put (at the destination under destination-bonus rewards, or stuck)


def policy_values(env: Environment, policy: np.ndarray, tolerance: float = 1e-10, max_sweeps: int = 1_000_000,
                  progress: Callable[[ProgressReport], None] | None = None) -> np.ndarray:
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
            new[env.hazards] = 0.0
        else:
            stay_value = np.zeros((n, g))
            stay_value[at_goal] = env.goal_bonus
            new[stays] = (stay_value + env.rewards.gamma * v)[stays]
        change = np.abs(new - v).max(initial=0.0)
        v = new
        if change <= tolerance * max(1.0, np.abs(v).max(initial=0.0)):
            break
        if progress and sweep % SWEEPS_PER_REPORT == 0:
            progress(ProgressReport(sweep, None, phase="value-iteration"))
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
