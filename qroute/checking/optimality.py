"""How good the learned routes are, measured against the exact answers of ``qroute.mdp.exact``.

For every trained (start, goal) pair with start != goal that the layout connects:
- without slip, the greedy route is compared with the shortest route (hops, or total distance when
  the layout gives distances); the gap is how much longer it is, None if it never arrives;
- with slip, the exact value of following the greedy policy is compared with the exact optimal
  (Bellman) value; the gap is how much value the policy loses.
A pair is good by the model's yardstick (``default_yardstick``): a gap within the tolerance
("shortest", or "optimal" under slip), or for SARSA's on-policy routes a route that arrives ("arrival").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from qroute.mdp.exact import STAY, bellman_values, policy_values, shortest_distances
from qroute.model.records import CheckRecord
from qroute.model.trained import Model
from qroute.progress import ProgressReport

RELATIVE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class CheckReport:
    pairs: int  # connected ordered pairs, start != goal
    optimal: int  # of those, how many the greedy policy serves optimally
    unreachable: int  # ordered pairs the layout does not connect at all
    worst_gap: float | None  # the largest gap; None when some pair never arrives
    worst_pairs: list[tuple[int, int, float | None]]  # (start, goal, gap), worst first
    measure: str  # what a gap counts: "hops", "distance" or "value"
    yardstick: str = "shortest"  # what counts as good: "shortest", "optimal" (under slip) or "arrival"
    never_arrive: int = 0  # pairs whose greedy route never arrives

    @property
    def optimal_fraction(self) -> float:
        return self.optimal / self.pairs if self.pairs else 1.0

    def record(self) -> CheckRecord:
        """What the model's training record keeps of this check (``training["check"]``)."""
        return {
            "pairs": self.pairs,
            "optimal": self.optimal,
            "unreachable": self.unreachable,
            "measure": self.measure,
            "yardstick": self.yardstick,
            "never_arrive": self.never_arrive,
        }


YARDSTICKS = ("shortest", "optimal", "arrival")


def default_yardstick(model: Model) -> str:
    """What a pair is judged by: SARSA learns the value of the exploring policy it follows, whose
    routes keep a safe distance from costly mistakes, so its routes are judged by whether they
    arrive; other methods by the shortest route, or under slip the optimal (Bellman) value."""
    if model.options.get("method") == "sarsa":
        return "arrival"
    return "optimal" if model.slip > 0 else "shortest"


def default_tolerance(model: Model) -> float:
    """How far from the optimum still counts as optimal: exact without slip; under slip, half the
    smallest reward or cost of one move, since sampled slips leave near-ties that cannot matter."""
    if model.slip == 0:
        return 0.0
    env = model.environment
    return 0.5 * float(np.abs(env.move_reward).min(initial=1.0))


def check_model(
    model: Model,
    worst: int = 5,
    tolerance: float | None = None,
    hops: np.ndarray | None = None,
    progress: Callable[[ProgressReport], None] | None = None,
    yardstick: str | None = None,
) -> CheckReport:
    """Compare the greedy policy with the exact optimum for every trained pair (module docstring).

    A pair is optimal when its gap is at most ``tolerance`` (default: ``default_tolerance``), plus
    float rounding (a millionth of the value). ``hops``: the shortest route in moves from every
    location to every trained goal, if already known (training computes it). ``progress``: see
    ``qroute.progress`` (phases "checking", and "value-iteration" under slip)."""
    return judge_model(model, worst, tolerance, hops, progress, yardstick)[0]


def judge_model(
    model: Model,
    worst: int = 5,
    tolerance: float | None = None,
    hops: np.ndarray | None = None,
    progress: Callable[[ProgressReport], None] | None = None,
    yardstick: str | None = None,
) -> tuple[CheckReport, np.ndarray]:
    """``check_model``'s report, and which goals fail it, (G,) bool: those with a pair off the
    yardstick (training under slip keeps learning those, ``qroute.learning.polish``)."""
    tolerance = default_tolerance(model) if tolerance is None else tolerance
    yardstick = default_yardstick(model) if yardstick is None else yardstick
    if yardstick != "arrival":  # within the tolerance of the optimum: the shortest route, or the Bellman value under slip
        yardstick = "optimal" if model.slip > 0 else "shortest"
    layout = model.layout
    goals = model.goals
    n, g = layout.size, len(goals)
    columns = np.arange(g)
    if model.slip == 0:
        measure = "hops" if not layout.weighted else "distance"
        best = (
            hops
            if hops is not None and not layout.weighted
            else shortest_distances(layout, goals, hops=not layout.weighted, progress=progress, phase="checking")
        )
        reachable = np.isfinite(best)
        # Only goals with a route that is not tight all the way need their routes measured.
        picked = loose_columns(model, best)
        best = best.T[picked]  # (picked goals, N), as are the arrays below
        with np.errstate(invalid="ignore"):  # (inf - inf where a location cannot reach a goal: not a pair)
            gap = _route_lengths_by_goal(model, picked) - best
    else:
        measure = "value"
        env = model.environment
        q_star, stay_star, _ = bellman_values(env, progress=progress)
        best = env.values(q_star, stay_star)
        policy = model.best_moves.copy()
        if not model.rewards.terminal:  # at its destination the greedy robot stays if staying is best
            best_q = np.where(policy[goals, columns] >= 0, model.q[np.maximum(policy[goals, columns], 0), columns], -np.inf)
            policy[goals, columns] = np.where(model.q_stay >= best_q, STAY, policy[goals, columns])
        learned = policy_values(env, policy, progress=progress)
        reachable = np.isfinite(
            hops if hops is not None else shortest_distances(layout, goals, hops=True, progress=progress, phase="checking")
        )
        gap = np.ascontiguousarray(np.where(learned <= env.stuck_value, np.inf, best - learned).T)
        best = np.ascontiguousarray(best.T)
        picked = columns
    if progress:
        progress(ProgressReport(g, g, phase="checking"))
    pair_count = int(np.count_nonzero(reachable)) - g  # every goal reaches itself: not a pair
    pairs = reachable.T[picked]
    pairs[np.arange(len(picked)), goals[picked]] = False
    looping = pairs & ~np.isfinite(gap)
    if yardstick == "arrival":
        bad = looping
    else:
        bad = pairs & ~(gap <= tolerance)  # the allowed gap is a little more: look at these only
        near = np.flatnonzero(bad & ~looping)
        near_best = best.reshape(-1)[near]
        allowed = tolerance + RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(np.where(np.isfinite(near_best), near_best, 0.0)))
        bad.reshape(-1)[near[gap.reshape(-1)[near] <= allowed]] = False
    bad_count = int(np.count_nonzero(bad))
    worst_pairs = []
    for c, s in _worst(gap, bad, worst):
        value = max(float(gap[c, s]), 0.0)
        worst_pairs.append((s, int(goals[picked[c]]), None if not np.isfinite(value) else value))
    largest = float(np.max(gap, where=pairs, initial=0.0))  # (a gap below 0 is float rounding: 0)
    worst_gap = None if not np.isfinite(largest) else largest
    starts = n - len(layout.hazards)  # a trip never starts in a hazard: not a pair without a route
    failing = np.zeros(g, dtype=bool)
    failing[picked] = bad.any(axis=1)
    report = CheckReport(
        pair_count,
        pair_count - bad_count,
        starts * g - pair_count - g,
        worst_gap,
        worst_pairs,
        measure,
        yardstick,
        int(np.count_nonzero(looping)),
    )
    return report, failing


def _worst(gap: np.ndarray, bad: np.ndarray, worst: int) -> list[tuple[int, int]]:
    """The ``worst`` largest gaps where ``bad`` (both (goals, N)) as (goal column, start), largest
    first; equal gaps by start, then goal column (a start's row of the (N, goals) table first).
    Routes that never arrive come first; only the rest are ranked, since an under-trained model
    has millions of those and a handful of gaps to list."""
    if worst <= 0:
        return []
    endless = bad & (gap == np.inf)
    chosen = _first_by_start(endless, worst)
    need = worst - len(chosen)
    if need == 0:
        return chosen
    g, n = gap.shape
    flat = np.flatnonzero(bad & ~endless)
    values = np.maximum(gap.reshape(-1)[flat], 0.0)
    values[np.isnan(values)] = -1.0  # (never for a pair; last if it were)
    if flat.size > need:
        cut = np.partition(values, flat.size - need)[flat.size - need]  # the need-th largest
        above = np.flatnonzero(values > cut)
        level = np.flatnonzero(values == cut)
        if level.size > need - above.size:
            order = (flat[level] % n) * g + flat[level] // n
            level = level[np.argpartition(order, need - above.size - 1)[: need - above.size]]
        picked = np.concatenate([above, level])
        flat, values = flat[picked], values[picked]
    starts, columns = flat % n, flat // n
    ranked = np.lexsort((columns, starts, -values))
    return chosen + [(int(columns[i]), int(starts[i])) for i in ranked]


def _first_by_start(mask: np.ndarray, k: int) -> list[tuple[int, int]]:
    """The first ``k`` (goal column, start) where ``mask`` ((goals, N)) holds, by start, then column."""
    found: list[tuple[int, int]] = []
    for start in np.flatnonzero(mask.any(axis=0)).tolist():
        found.extend((int(c), start) for c in np.flatnonzero(mask[:, start])[: k - len(found)])
        if len(found) >= k:
            break
    return found


def loose_columns(model: Model, best: np.ndarray) -> np.ndarray:
    """The goals (column numbers) for which some connected start's greedy route is not a shortest one.

    A greedy move is *tight* when the length left after it plus its own length is the shortest
    length from where it starts. A route is shortest exactly when all of its moves are tight (each
    tight move shortens what is left, so such a route arrives), so a goal whose connected
    locations all make tight moves has nothing but shortest routes; ``best``: (N, G) shortest lengths.
    """
    layout = model.layout
    goals = model.goals
    g = len(goals)
    best_moves = model.best_moves
    flat_next = model.next_hops.astype(np.int64)
    np.maximum(flat_next, 0, out=flat_next)
    flat_next *= g
    flat_next += np.arange(g)
    after = best.ravel()[flat_next]
    if layout.weighted:
        after += np.append(layout.distances, np.inf)[best_moves]  # no move (-1) reads the inf
    else:
        after += 1.0
        after[best_moves < 0] = np.inf
    tight = after == best
    tight[goals, np.arange(g)] = True
    tight |= np.isinf(best)  # not connected: nothing to judge
    return np.flatnonzero(~tight.all(axis=0))


def route_lengths(model: Model, columns: np.ndarray | None = None) -> np.ndarray:
    """The length of every greedy route (hops, or distance), (N, G) or (N, len(columns)); inf where
    it never arrives (``_route_lengths_by_goal``, transposed)."""
    return _route_lengths_by_goal(model, columns).T


def _route_lengths_by_goal(model: Model, columns: np.ndarray | None = None) -> np.ndarray:
    """``route_lengths`` goal by goal: (G, N) or (len(columns), N).

    Pointer doubling along the policy: rounds of whole-array gathers, not a walk per pair. Each goal's
    locations are kept together (goal-major), so a gather stays within one goal's N entries. A goal
    is done as soon as a round brings none of its starts to it: the routes that arrive form a tree
    under the goal, whose route lengths in moves run 0, 1, ... up to its depth, so a round that
    finds no route of 2^(k-1) + 1 to 2^k moves has found them all (the rest go round in loops, and
    need no more rounds, however long their loops). The lengths are summed in the same order as
    doubling every pair to the end would sum them (after arriving, a route adds only zeros).
    """
    layout = model.layout
    picked = np.arange(len(model.goals)) if columns is None else np.asarray(columns, dtype=np.int64)
    goals = model.goals[picked]
    n, g = layout.size, len(goals)
    step_length = np.ones(layout.move_count) if not layout.weighted else layout.distances
    # float32 holds whole hop counts exactly; distances keep float64
    dtype = np.float64 if layout.weighted else np.float32
    out = np.full((g, n), np.inf, dtype=dtype)
    if g == 0:
        return out
    rows = np.arange(g)
    moves = model.best_moves.T[picked]  # (G, N): each goal's greedy move from every location
    length = np.append(step_length, np.inf).astype(dtype)[moves]  # no move (-1) reads the inf
    length[rows, goals] = 0.0
    index = np.int32 if g * n < 2**31 else np.int64
    pointer: np.ndarray = np.append(layout.targets, -1).astype(index)[moves]  # where each goal's greedy robot goes next
    del moves
    pointer[rows, goals] = goals
    stuck = pointer < 0
    pointer += (np.arange(g, dtype=index) * n)[:, None]  # as flat positions in the (G, N) arrays
    pointer[stuck] = np.flatnonzero(stuck).astype(index)  # stuck: stays where it is, never arrives
    del stuck
    goal_at: np.ndarray = (rows * n + goals).astype(index)  # each goal's own entry
    live = rows  # the goals (rows of ``out``) still in the arrays
    arrived = np.zeros(g, dtype=np.int64)  # starts at their goal after the last round
    done = np.zeros(g, dtype=bool)  # goals whose arriving routes are all found
    ahead, hopped, there = np.empty_like(length), np.empty_like(pointer), np.empty(pointer.shape, dtype=bool)  # reused buffers
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        # every pointer is in range: "clip" only spares take its bounds check and its copy
        np.take(length.reshape(-1), pointer.reshape(-1), out=ahead.reshape(-1), mode="clip")
        length += ahead
        np.take(pointer.reshape(-1), pointer.reshape(-1), out=hopped.reshape(-1), mode="clip")
        pointer, hopped = hopped, pointer
        np.equal(pointer, goal_at[:, None], out=there)
        count = np.count_nonzero(there, axis=1)
        done |= count == arrived  # (a done goal's arriving routes stay as they are: they only add zeros)
        arrived = count
        if done.all():
            break
        if np.count_nonzero(done) >= len(live) // 2:  # drop the done goals from the arrays
            out[live[done]] = np.where(there[done], length[done], np.inf)
            keep = np.flatnonzero(~done)
            shift: np.ndarray = ((keep - np.arange(keep.size)) * n).astype(index)  # the kept rows move up
            live, arrived, goal_at, done = live[keep], arrived[keep], goal_at[keep] - shift, done[keep]
            length, pointer = length[keep], pointer[keep] - shift[:, None]
            ahead, hopped, there = np.empty_like(length), np.empty_like(pointer), np.empty(pointer.shape, dtype=bool)
    out[live] = np.where(pointer == goal_at[:, None], length, np.inf)
    return out
