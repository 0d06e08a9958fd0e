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
        best = best[:, picked]
        with np.errstate(invalid="ignore"):
            gap = route_lengths(model, picked) - best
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
        gap = np.where(learned <= env.stuck_value, np.inf, best - learned)
        picked = columns
    if progress:
        progress(ProgressReport(g, g, phase="checking"))
    pair_count = int(np.count_nonzero(reachable)) - g  # every goal reaches itself: not a pair
    at_goal = np.zeros(gap.shape, dtype=bool)
    at_goal[goals[picked], np.arange(len(picked))] = True
    pairs = reachable[:, picked] & ~at_goal
    allowed = tolerance + RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(np.where(np.isfinite(best), best, 0.0)))
    looping = pairs & ~np.isfinite(gap)
    bad = looping if yardstick == "arrival" else pairs & ~(gap <= allowed)
    gap = np.where(pairs, np.maximum(gap, 0.0), -1.0)  # -1: not a pair
    flat_bad = np.flatnonzero(bad)
    order = flat_bad[np.argsort(-gap.ravel()[flat_bad], kind="stable")[:worst]]
    worst_pairs = []
    for flat in order:
        s, c = np.unravel_index(flat, gap.shape)
        value = float(gap[s, c])
        worst_pairs.append((int(s), int(goals[picked[c]]), None if not np.isfinite(value) else value))
    largest = float(gap.max(initial=0.0))
    worst_gap = None if not np.isfinite(largest) else largest
    starts = n - len(layout.hazards)  # a trip never starts in a hazard: not a pair without a route
    return CheckReport(
        pair_count,
        pair_count - len(flat_bad),
        starts * g - pair_count - g,
        worst_gap,
        worst_pairs,
        measure,
        yardstick,
        int(np.count_nonzero(looping)),
    )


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
    it never arrives.

    Pointer doubling along the policy: log2(N) rounds of whole-array gathers, not a walk per pair.
    """
    layout = model.layout
    picked = np.arange(len(model.goals)) if columns is None else np.asarray(columns)
    goals = model.goals[picked]
    n, g = layout.size, len(goals)
    index = np.arange(g)
    step_length = np.ones(layout.move_count) if not layout.weighted else layout.distances
    # float32 holds whole hop counts exactly; distances keep float64
    length = np.append(step_length, np.inf).astype(np.float64 if layout.weighted else np.float32)[model.best_moves[:, picked]]
    length[goals, index] = 0.0  # (no move, -1, read the inf at the end)
    next_hops = model.next_hops[:, picked]
    pointer = np.where(next_hops >= 0, next_hops, np.arange(n)[:, None]).astype(np.int32)
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        length = length + length[pointer, index]
        pointer = pointer[pointer, index]
    return np.where(pointer == goals[None, :], length, np.inf)
