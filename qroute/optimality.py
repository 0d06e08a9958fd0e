"""How good the learned routes are, measured against the exact answers of ``qroute.exact``.

For every trained (start, goal) pair with start != goal that the layout connects:
- without slip, the greedy route is compared with the shortest route (hops, or total distance when
  the layout gives distances); the gap is how much longer it is, None if it never arrives;
- with slip, the exact value of following the greedy policy is compared with the exact optimal
  (Bellman) value; the gap is how much value the policy loses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qroute.exact import STAY, bellman_values, policy_values, shortest_distances
from qroute.model import Model

RELATIVE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class CheckReport:
    pairs: int                     # connected ordered pairs, start != goal
    optimal: int                   # of those, how many the greedy policy serves optimally
    unreachable: int               # ordered pairs the layout does not connect at all
    worst_gap: float | None        # the largest gap; None when some pair never arrives
    worst_pairs: list[tuple[int, int, float | None]]  # (start, goal, gap), worst first
    measure: str                   # what a gap counts: "hops", "distance" or "value"

    @property
    def optimal_fraction(self) -> float:
        return self.optimal / self.pairs if self.pairs else 1.0


def default_tolerance(model: Model) -> float:
    """How far from the optimum still counts as optimal: exact without slip; under slip, half the
    smallest reward or cost of one move, since sampled slips leave near-ties that cannot matter."""
    if model.slip == 0:
        return 0.0
    env = model.environment
    return 0.5 * float(np.abs(env.move_reward).min(initial=1.0))


def check_model(model: Model, worst: int = 5, tolerance: float | None = None, hops: np.ndarray | None = None) -> CheckReport:
    """Compare the greedy policy with the exact optimum for every trained pair (module docstring).

    A pair is optimal when its gap is at most ``tolerance`` (default: ``default_tolerance``), plus
    float rounding (a millionth of the value). ``hops``: the shortest route in moves from every
    location to every trained goal, if already known (training computes it)."""
    tolerance = default_tolerance(model) if tolerance is None else tolerance
    layout = model.layout
    goals = model.goals
    columns = np.arange(len(goals))
    at_goal = np.zeros((layout.size, len(goals)), dtype=bool)
    at_goal[goals, columns] = True
    if model.slip == 0:
        measure = "hops" if not layout.weighted else "distance"
        best = hops if hops is not None and not layout.weighted else shortest_distances(layout, goals, hops=not layout.weighted)
        learned = route_lengths(model)
        reachable = np.isfinite(best)
        with np.errstate(invalid="ignore"):
            gap = learned - best
    else:
        measure = "value"
        env = model.environment
        q_star, stay_star, _ = bellman_values(env)
        best = env.values(q_star, stay_star)
        policy = model.best_moves.copy()
        if not model.rewards.terminal:  # at its destination the greedy robot stays if staying is best
            best_q = np.where(policy[goals, columns] >= 0, model.q[np.maximum(policy[goals, columns], 0), columns], -np.inf)
            policy[goals, columns] = np.where(model.q_stay >= best_q, STAY, policy[goals, columns])
        learned = policy_values(env, policy)
        reachable = np.isfinite(hops if hops is not None else shortest_distances(layout, goals, hops=True))
        gap = np.where(learned <= env.stuck_value, np.inf, best - learned)
    pairs = reachable & ~at_goal
    tolerance = tolerance + RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(np.where(np.isfinite(best), best, 0.0)))
    ok = pairs & (gap <= tolerance)
    gap = np.where(pairs, np.maximum(gap, 0.0), -1.0)  # -1: not a pair
    order = np.argsort(-gap, axis=None, kind="stable")[:worst]
    worst_pairs = []
    for flat in order:
        s, c = np.unravel_index(flat, gap.shape)
        if gap[s, c] <= tolerance[s, c]:
            break
        value = float(gap[s, c])
        worst_pairs.append((int(s), int(goals[c]), None if not np.isfinite(value) else value))
    if pairs.any():
        largest = float(gap[pairs].max())
        worst_gap = None if not np.isfinite(largest) else largest
    else:
        worst_gap = 0.0
    return CheckReport(int(pairs.sum()), int(ok.sum()), int((~reachable).sum()), worst_gap, worst_pairs, measure)


def route_lengths(model: Model) -> np.ndarray:
    """The length of every greedy route (hops, or distance), (N, G); inf where it never arrives.

    Pointer doubling along the policy: log2(N) rounds of whole-array gathers, not a walk per pair.
    """
    layout = model.layout
    goals = model.goals
    n, g = layout.size, len(goals)
    columns = np.arange(g)
    step_length = np.ones(layout.move_count) if not layout.weighted else layout.distances
    # float32 holds whole hop counts exactly; distances keep float64
    length = np.append(step_length, np.inf).astype(np.float64 if layout.weighted else np.float32)[model.best_moves]
    length[goals, columns] = 0.0  # (no move, -1, read the inf at the end)
    pointer = np.where(model.next_hops >= 0, model.next_hops, np.arange(n)[:, None]).astype(np.int32)
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        length = length + length[pointer, columns]
        pointer = pointer[pointer, columns]
    return np.where(pointer == goals[None, :], length, np.inf)
