"""Exact answers, for judging what was learned: shortest routes and Bellman values.

These are the independent yardsticks that ``train``'s summary and ``qroute check`` compare the
learned policy with. They are planning algorithms, not learning: they read the layout's moves.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from qroute.layouts.layout import Layout
from qroute.mdp.environment import Environment
from qroute.progress import SWEEPS_PER_REPORT, ProgressReport


def shortest_distances(
    layout: Layout, goals: np.ndarray, hops: bool = False, progress: Callable[[ProgressReport], None] | None = None, phase: str = "planning"
) -> np.ndarray:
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
        chunk = goals[first : first + batch]
        dist[:, first : first + len(chunk)] = (
            dijkstra(reverse, directed=True, unweighted=unweighted, indices=chunk).reshape(len(chunk), n).T
        )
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
NUMPY_WORD_SECONDS = 4e-9  # per location or move, per 64 goals, per level
NUMPY_LEVEL_SECONDS = 5e-5  # per level: the numpy calls themselves
SCIPY_ENTRY_SECONDS = 1.6e-8  # per location or move, per goal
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


def bellman_values(
    env: Environment, tolerance: float = 1e-9, max_sweeps: int | None = None, progress: Callable[[ProgressReport], None] | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve the Bellman optimality equation under the environment's slip model.

    Q(s,a) = sum_s' P(s'|s,a) [R(s,a,s') + gamma V(s')], V(s) = max_a Q(s,a), by value iteration
    in float64 until no value moves more than ``tolerance`` (relative to the largest value).
    Returns Q (M, G), the stay values (G,) and the sweeps taken. ``progress`` hears of every
    ``SWEEPS_PER_REPORT`` sweeps (phase "value-iteration", total None) and of what ended them
    (``value_iteration``).
    """
    solution = value_iteration(env, tolerance, max_sweeps, progress)
    return solution.q, solution.q_stay, solution.sweeps


@dataclass
class Solution:
    q: np.ndarray
    q_stay: np.ndarray
    sweeps: int  # value iteration sweeps, plus one per policy improvement
    ended: str  # "settled" (sweeps), "solved" (policy iteration reached a stable policy) or "sweep cap"

    @property
    def settled(self) -> bool:
        return self.ended != "sweep cap"


def value_iteration(
    env: Environment, tolerance: float = 1e-9, max_sweeps: int | None = None, progress: Callable[[ProgressReport], None] | None = None
) -> Solution:
    """``bellman_values`` with what ended it. Value iteration sweeps until its values settle; when
    they have not after ``ITERATE_BEFORE_SOLVING`` sweeps (a discount near 1 under slip) and the
    layout is small enough for direct solves, it goes on by policy iteration from its greedy
    policy (each policy solved exactly) until an improvement changes no value more than
    ``tolerance``; otherwise it stops at ``max_sweeps`` (``SWEEP_CAP``) and says so."""
    max_sweeps = SWEEP_CAP if max_sweeps is None else max_sweeps
    g = env.goal_count
    q = np.zeros((env.layout.move_count, g))
    q_stay = np.zeros(g)
    # Under the living penalty, a location that cannot reach the goal would sink forever at gamma 1.
    unreachable = ~_reachable(env) if env.rewards.terminal else None
    if unreachable is not None:
        unreachable[env.hazards] = False  # terminal: worth 0
    solve = direct_solvable(env)
    sweep = 0
    ended = "sweep cap"
    for sweep in range(1, max_sweeps + 1):
        q, q_stay, change, scale = _sweep(env, q, q_stay, unreachable)
        if change <= tolerance * scale:
            ended = "settled"
            break
        if progress and sweep % SWEEPS_PER_REPORT == 0:
            progress(ProgressReport(sweep, None, phase="value-iteration"))
        if solve and sweep >= ITERATE_BEFORE_SOLVING:
            q, q_stay, improvements, ended = _policy_iteration(env, q, q_stay, tolerance)
            sweep += improvements
            break
    if progress and ended != "settled":  # settling by sweeps simply ends the phase, as training does
        progress(ProgressReport(sweep, sweep, phase="value-iteration", ended=ended))
    return Solution(q, q_stay, sweep, ended)


def _sweep(env: Environment, q: np.ndarray, q_stay: np.ndarray, unreachable: np.ndarray | None):
    g = env.goal_count
    v = env.values(q, q_stay)
    if unreachable is not None:
        v[unreachable] = env.stuck_value
    new_q = expected_move_values(env, v)
    new_stay = q_stay if env.rewards.terminal else env.goal_bonus + env.rewards.gamma * v[env.goals, np.arange(g)]
    change = max(np.abs(new_q - q).max(initial=0.0), np.abs(new_stay - q_stay).max(initial=0.0))
    scale = max(1.0, np.abs(new_q).max(initial=0.0))
    return new_q, new_stay, change, scale


def _greedy(env: Environment, q: np.ndarray, q_stay: np.ndarray) -> np.ndarray:
    g = env.goal_count
    columns = np.arange(g)
    policy = env.moves.best_moves(q)
    if not env.rewards.terminal:  # at its destination the robot stays if staying is best
        at = policy[env.goals, columns]
        best_q = np.where(at >= 0, q[np.maximum(at, 0), columns], -np.inf)
        policy[env.goals, columns] = np.where(q_stay >= best_q, STAY, at)
    return policy


def _policy_iteration(env: Environment, q: np.ndarray, q_stay: np.ndarray, tolerance: float):
    p = transition_matrix(env)
    g = env.goal_count
    for improvement in range(1, POLICY_ITERATIONS + 1):
        v = _direct_policy_values(env, _greedy(env, q, q_stay), p)
        env.settle_goals(v, q_stay)
        new_q = expected_move_values(env, v)
        new_stay = q_stay if env.rewards.terminal else env.goal_bonus + env.rewards.gamma * v[env.goals, np.arange(g)]
        change = max(np.abs(new_q - q).max(initial=0.0), np.abs(new_stay - q_stay).max(initial=0.0))
        scale = max(1.0, np.abs(new_q).max(initial=0.0))
        q, q_stay = new_q, new_stay
        if change <= tolerance * scale:
            return q, q_stay, improvement, "solved"
    return q, q_stay, POLICY_ITERATIONS, "sweep cap"


STAY = -1  # in a policy: stay put (at the destination under destination-bonus rewards, or stuck)


def policy_values(
    env: Environment,
    policy: np.ndarray,
    tolerance: float = 1e-10,
    max_sweeps: int | None = None,
    progress: Callable[[ProgressReport], None] | None = None,
) -> np.ndarray:
    """The exact value of following ``policy`` ((N, G) move ids, or STAY) from every location, (N, G).

    In float64 under the slip model. Under the living penalty, a location from which the policy
    has no chance of arriving (its own moves and their slips considered) gets the environment's
    floor value, far below any value a route can have. Small layouts (``direct_solvable``) are
    solved directly, (I - gamma P) V = R by sparse LU; larger ones by sweeps until no value moves
    more than ``tolerance`` of the largest, or ``max_sweeps`` (``SWEEP_CAP``). ``progress`` hears of
    every ``SWEEPS_PER_REPORT`` sweeps and, at the end, of what ended them (``ProgressReport.ended``:
    "solved", "settled" or "sweep cap").
    """
    if direct_solvable(env):
        values = _direct_policy_values(env, policy)
        if progress:
            progress(ProgressReport(1, 1, phase="value-iteration", ended="solved"))
        return values
    return _swept_policy_values(env, policy, tolerance, SWEEP_CAP if max_sweeps is None else max_sweeps, progress)


def _swept_policy_values(
    env: Environment, policy: np.ndarray, tolerance: float, max_sweeps: int, progress: Callable[[ProgressReport], None] | None
) -> np.ndarray:
    layout = env.layout
    n, g = layout.size, env.goal_count
    columns = np.arange(g)
    v = np.zeros((n, g))
    stays = policy == STAY
    moves = np.where(stays, 0, policy)
    at_goal = (env.goals, columns)
    floor = float(env.stuck_value)
    never = None
    if env.rewards.terminal:
        never = _never_arrives(env, policy, transition_matrix(env)) if layout.move_count else np.ones((n, g), dtype=bool)
    ended = "sweep cap"
    sweep = 0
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
            ended = "settled"
            break
        if progress and sweep % SWEEPS_PER_REPORT == 0:
            progress(ProgressReport(sweep, None, phase="value-iteration"))
    if progress and ended != "settled":
        progress(ProgressReport(sweep, sweep, phase="value-iteration", ended=ended))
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


# ----------------------------------------------------------------------------------------------
# Bounded solvers: a direct sparse solve where the system is small enough, sweeps with a cap
# elsewhere, and a word on what ended them (``ProgressReport.ended``).

SWEEP_CAP = 20_000  # sweeps at most, of policy evaluation or value iteration, by default
DIRECT_LOCATIONS = 5_000  # policy evaluation solves (I - gamma P) V = R directly up to this many locations
DIRECT_UNKNOWNS = 1 << 22  # ... and this many locations x goals, in chunks of goals
DIRECT_CHUNK = 1 << 16  # unknowns per sparse solve
ITERATE_BEFORE_SOLVING = 2_000  # value iteration sweeps before it switches to policy iteration
POLICY_ITERATIONS = 200  # improvements at most


def direct_solvable(env: Environment) -> bool:
    n = env.layout.size
    return n <= DIRECT_LOCATIONS and n * env.goal_count <= DIRECT_UNKNOWNS


def transition_matrix(env: Environment):
    """P (M, N) as a scipy CSR matrix: the probability that choosing move m ends at each location,
    under the slip model (as ``expected_move_values`` weighs them)."""
    from scipy.sparse import csr_matrix

    layout = env.layout
    m = layout.move_count
    moves = np.arange(m)
    targets = layout.targets
    if env.slip <= 0:
        return csr_matrix((np.ones(m), (moves, targets)), shape=(m, layout.size))
    if layout.slip_to == "sides":
        left = env.side_moves(moves, env.sources, True)
        right = env.side_moves(moves, env.sources, False)
        rows = np.concatenate([moves, moves, moves])
        cols = np.concatenate([targets, targets[left], targets[right]])
        weights = np.concatenate([np.full(m, 1 - env.slip), np.full(2 * m, env.slip / 2)])
        return csr_matrix((weights, (rows, cols)), shape=(m, layout.size))  # duplicates are summed
    degrees = env.moves.degrees[env.sources]
    indptr = layout.indptr
    # every move of the same location: (chosen, other) pairs
    chosen = np.repeat(moves, degrees)
    offsets = np.arange(len(chosen)) - np.repeat(np.cumsum(degrees) - degrees, degrees)
    other = indptr[env.sources[chosen]] + offsets
    single = degrees[chosen] <= 1
    weight = np.where(other == chosen, np.where(single, 1.0, 1 - env.slip), env.slip / np.maximum(degrees[chosen] - 1, 1))
    return csr_matrix((weight, (chosen, targets[other])), shape=(m, layout.size))


def _never_arrives(env: Environment, policy: np.ndarray, p) -> np.ndarray:
    """Under the living penalty: the locations (N, G) from which the policy, slips included, has no
    chance of arriving at the goal; staying put never arrives. (As before: a hazard's own move
    decides whether a route through it counts as arriving.)"""
    n, g = env.layout.size, env.goal_count
    chunk = max(1, DIRECT_CHUNK // max(1, n))  # searched a chunk of goals at a time: memory stays small
    if g > chunk:
        never = np.empty((n, g), dtype=bool)
        for first in range(0, g, chunk):
            cols = slice(first, min(g, first + chunk))
            never[:, cols] = _never_arrives_of(n, env.goals[cols], policy[:, cols], p)
        return never
    return _never_arrives_of(n, env.goals, policy, p)


def _never_arrives_of(n: int, goals: np.ndarray, policy: np.ndarray, p) -> np.ndarray:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    g = len(goals)
    columns = np.arange(g)
    ends = np.zeros((n, g), dtype=bool)
    ends[goals, columns] = True
    moving = (policy >= 0) & ~ends
    s, c = np.nonzero(moving)
    if p.shape[0] == 0 or len(s) == 0:
        return ~ends
    rows = p[policy[s, c]]
    counts = np.diff(rows.indptr)
    node = np.repeat(c * n + s, counts)
    nxt = np.repeat(c, counts) * n + rows.indices
    start = n * g  # one extra node leading to every end, searched over the reversed moves
    end_nodes = np.flatnonzero(ends.T.ravel())
    graph = csr_matrix(
        (np.ones(len(node) + len(end_nodes)), (np.concatenate([nxt, np.full(len(end_nodes), start)]), np.concatenate([node, end_nodes]))),
        shape=(start + 1, start + 1),
    )
    found = breadth_first_order(graph, start, directed=True, return_predecessors=False)
    arrives = np.zeros(start + 1, dtype=bool)
    arrives[found] = True
    return ~arrives[:start].reshape(g, n).T


def _direct_policy_values(env: Environment, policy: np.ndarray, p=None) -> np.ndarray:
    """``policy_values`` by sparse linear solves, chunks of goals at a time."""
    from scipy.sparse import csr_matrix, identity
    from scipy.sparse.linalg import spsolve

    layout = env.layout
    n, g = layout.size, env.goal_count
    gamma = float(env.rewards.gamma)
    columns = np.arange(g)
    p = transition_matrix(env) if p is None else p
    stays = policy == STAY
    moves = np.where(stays, 0, policy)
    # R of each chosen move: expected_move_values of V = 0
    reward = expected_move_values(env, np.zeros((n, g))) if layout.move_count else np.zeros((0, g))
    fixed = np.zeros((n, g), dtype=bool)
    value = np.zeros((n, g))
    at_goal = (env.goals, columns)
    if env.rewards.terminal:
        never = _never_arrives(env, policy, p)
        fixed |= stays | never
        value[stays | never] = float(env.stuck_value)
        fixed[at_goal] = True
        value[at_goal] = 0.0
        fixed[env.hazards] = True
        value[env.hazards] = 0.0
    else:  # staying: V = bonus + gamma V (gamma < 1 here), so bonus / (1 - gamma) at the goal, else 0
        stay_value = np.zeros((n, g))
        stay_value[at_goal] = env.goal_bonus
        fixed |= stays
        value[stays] = (stay_value / (1.0 - gamma))[stays]
    chunk = max(1, DIRECT_CHUNK // max(1, n))
    for first in range(0, g, chunk):
        cols = columns[first : first + chunk]
        k = len(cols)
        sub_fixed = fixed[:, cols].T.ravel()  # unknown i = column j * n + location s
        c = np.repeat(np.arange(k), n)
        free = np.flatnonzero(~sub_fixed)
        rhs = value[:, cols].T.ravel().copy()
        if len(free):
            chosen = moves[:, cols].T.ravel()[free]
            rows = p[chosen]
            counts = np.diff(rows.indptr)
            i = np.repeat(free, counts)
            j = np.repeat(c[free], counts) * n + rows.indices
            a = identity(n * k, format="csr") - csr_matrix((gamma * rows.data, (i, j)), shape=(n * k, n * k))
            rhs[free] = reward[chosen, cols[c[free]]]
            solved = spsolve(a.tocsc(), rhs)
            rhs = np.where(sub_fixed, rhs, solved)
        value[:, cols] = rhs.reshape(k, n).T
    return value
