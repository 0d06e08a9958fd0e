"""The learning curve a training records for ``train --curve`` and ``show-training``.

**Points.** A point is recorded at the end of every chunk of episodes (``qroute.progress.Chunk``),
at the reference episode (below) and, without slip, at every ``every``-th episode, spaced so that
a training that uses its whole budget has about ``CURVE_POINTS`` of them; all at episodes whose TD
errors training measures anyway (so training's stopping rule sees exactly what it saw before
curves were recorded). A point holds:

- ``td_error``: the largest |TD error| of *learned* values measured since the previous point.
  A training that starts from the floor value ("no route known", see ``training._learn_from_floor``)
  replaces a value's floor by its first informed target; that jump is the floor's size (the
  largest value a route could lose, 10^7 and more), not an error of anything learned, so it is
  left out: only values already updated once count. Other trainings start from zero or an
  optimistic guess and every update counts.
- ``optimal_share`` (at a chunk's end, and on a sample without slip at every point of the first
  chunk, where the routes change most; else None): the share of the measured pairs that are good
  by ``check``'s yardstick at that episode (``qroute.checking.optimality.check_model``): on a shortest route, optimal under slip,
  or, for SARSA, arriving.
- ``unlearned`` (trainings from the floor value only): the share of Q-values still at the floor,
  of those that leave it by the training's end. Without slip, a value learned from the floor is
  usually exact at its first update (the first informed target comes along a shortest route), so
  the learned TD error stays 0 and what falls is this share.

**The reference** is the first measured episode whose learned TD error is above zero: the first
real update. ``train --curve`` draws every point's TD error divided by the reference's, so the
curve starts at 1 and its fall is visible whatever the rewards' scale.

**The sample.** Every trained pair is measured when locations x goals is at most
``SHARE_PAIRS`` (and, under slip, the goals at most ``SLIP_SHARE_GOALS``, since each check under
slip evaluates the policy of every goal); otherwise every start of a sample of the goals, as
many as make ``SAMPLE_PAIRS`` locations x goals (under slip at most ``SLIP_SHARE_GOALS``): the
goals whose counter-based draw (``qroute.learning.draws``, stream ``draws.CURVE``, keyed by the
seed and the goal's location) is smallest. The sample depends only on the seed, the layout and
the goals, and draws nothing from the training's generator, so the Q-values are the same as
before curves were recorded (and the same with or without ``--curve``: the curve is always
recorded, ``--curve`` only draws it).

**The judgement** is ``check``'s (``qroute.checking.optimality.check_model``), made on lengths
searched once (without slip) or on the optimum solved once (under slip, value iteration of the
measured goals), so a chunk's end costs a walk of the greedy routes, or a policy evaluation.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from qroute.learning import draws
from qroute.learning.plan import Plan
from qroute.mdp.environment import Environment
from qroute.mdp.exact import shortest_distances
from qroute.model.records import CurvePointRecord, CurveRecord, CurveReference, CurveSample
from qroute.model.trained import Model

CURVE_POINTS = 40  # points of a training that uses its whole budget, besides chunk ends
SHARE_PAIRS = 250_000  # every trained pair is measured up to this many locations x goals
SAMPLE_PAIRS = 50_000  # above, a sample of the goals: this many locations x goals
SLIP_SHARE_GOALS = 4  # under slip, goals measured at a point (a policy evaluation each)


def sample_columns(plan: Plan, goals: np.ndarray) -> np.ndarray | None:
    """Which of ``goals`` (column numbers) the share is measured on; None: all of them."""
    n, g = plan.layout.size, len(goals)
    if n * g <= SHARE_PAIRS and (plan.slip == 0 or g <= SLIP_SHARE_GOALS):
        return None
    most = max(1, SAMPLE_PAIRS // max(n, 1))
    if plan.slip > 0:
        most = min(most, SLIP_SHARE_GOALS)
    if g <= most:
        return None
    rank = draws.uniforms(draws.key(plan.options.seed, draws.CURVE), np.zeros(1, dtype=np.int64), goals)[0]
    return np.sort(np.argsort(rank, kind="stable")[:most])


class CurveRecorder:
    """Collects a training's learning curve (module docstring). ``goals``: the run's goals (all of
    the plan's, or a shard's); ``measure_every``: training measures TD errors every this many
    episodes; ``environment(goals)``: the environment of some of them, with the whole training's
    floor value; ``floor``: the start value of a training from the floor, else None;
    ``chunk_size``: episodes in a chunk."""

    def __init__(
        self,
        plan: Plan,
        goals: np.ndarray,
        measure_every: int,
        environment: Callable[[np.ndarray], Environment],
        floor: float | None = None,
        chunk_size: int = 0,
    ):
        self.plan = plan
        self.environment = environment  # the environment of some of the run's goals (training.goal_environment)
        self.chunk_size = chunk_size
        self.floor = floor  # the start value of a training from the floor, else None
        self.goals = goals
        self.every: int | None = None
        if plan.slip == 0:
            spacing = -(-plan.budget // (measure_every * CURVE_POINTS))  # ceiling
            self.every = measure_every * max(1, spacing)
        self.columns = sample_columns(plan, goals)
        picked = self.goals if self.columns is None else self.goals[self.columns]
        whole = plan.hops is not None and len(goals) == len(plan.goals)
        # the exact shortest lengths of the measured pairs, searched once (hops, or distances)
        if plan.layout.weighted:
            self.best = shortest_distances(plan.layout, picked, hops=False)
        elif whole:
            assert plan.hops is not None  # tested in whole
            self.best = plan.hops if self.columns is None else plan.hops[:, self.columns]
        else:  # a shard, or a plan without its search: the sample's own
            self.best = shortest_distances(plan.layout, picked, hops=True)
        self.yardstick = "arrival" if plan.options.method == "sarsa" else "optimal" if plan.slip > 0 else "shortest"
        self.points: list[CurvePointRecord] = []
        self.reference: CurveReference | None = None
        self.pairs: int | None = None
        self._td = 0.0
        self._env: Environment | None = None  # of the measured goals, made at the first share
        self._optimum: np.ndarray | None = None  # under slip: the exact optimal values of the measured goals
        self._unlearned: list[int] = []
        self._frozen_unlearned = 0

    def measured(self, episode: int, td_error: float) -> bool:
        """After an episode whose TD errors were measured (``td_error``: the largest of learned
        values): whether a point is due now (besides a chunk's end, which always has one)."""
        self._td = max(self._td, td_error)
        if self.reference is None and td_error > 0:
            self.reference = {"episode": episode, "td_error": td_error}
            return True
        return self.every is not None and episode % self.every == 0

    def wants_share(self, episode: int, point_due: bool, chunk_ends: bool) -> bool:
        """Whether the share is measured after this episode (module docstring)."""
        first_chunk = point_due and self.columns is not None and self.plan.slip == 0 and episode < self.chunk_size
        return chunk_ends or first_chunk

    def point(self, episode: int, share: float | None) -> None:
        self.points.append({"episode": episode, "td_error": self._td, "optimal_share": share})
        self._td = 0.0

    def count_unlearned(self, q: np.ndarray) -> None:
        """Training from the floor: count the Q-values still at it (before ``point``); ``q``: the
        goals still learning (the frozen ones were counted by ``frozen``)."""
        if self.floor is not None:
            self._unlearned.append(self._frozen_unlearned + int(np.count_nonzero(q <= self.floor)))

    def frozen(self, q: np.ndarray) -> None:
        """Goals that stop learning, with their final values (M, frozen goals)."""
        if self.floor is not None:
            self._frozen_unlearned += int(np.count_nonzero(q <= self.floor))

    def share(self, q_out: np.ndarray, stay_out: np.ndarray, active: np.ndarray, q: np.ndarray, q_stay: np.ndarray) -> float:
        """The share of the measured pairs good by the yardstick now. ``q_out``/``stay_out`` hold
        every goal of the run (frozen goals' final values); ``q``/``q_stay`` the goals still
        learning, which are the ``active`` columns of ``q_out``."""
        columns = np.arange(len(self.goals)) if self.columns is None else self.columns
        if q is q_out:
            q_now, stay_now = (q, q_stay) if self.columns is None else (q[:, columns], q_stay[columns])
        else:
            where = np.full(len(self.goals), -1, dtype=np.int64)
            where[active] = np.arange(len(active))
            live = where[columns]
            q_now, stay_now = q_out[:, columns], stay_out[columns]  # copies: fancy indexing
            q_now[:, live >= 0] = q[:, live[live >= 0]]
            stay_now[live >= 0] = q_stay[live[live >= 0]]
        plan = self.plan
        goals = self.goals[columns]
        if self._env is None:
            self._env = self.environment(goals)
        now = Model(plan.layout, goals, q_now, stay_now, plan.rewards, plan.slip, {}, {}, environment=self._env)
        return self._slip_share(now) if plan.slip > 0 else self._deterministic_share(now)

    def _slip_share(self, model: Model) -> float:
        """``check_model``'s judgement under slip, with the exact optimum solved once: a pair is
        good when the greedy policy's exact value is within check's tolerance of the optimal
        value, or, by the arrival yardstick, when the policy arrives."""
        from qroute.checking.optimality import RELATIVE_TOLERANCE, default_tolerance
        from qroute.mdp.exact import STAY, bellman_values, policy_values

        env = model.environment
        if self._optimum is None:
            q_star, stay_star, _ = bellman_values(env)
            self._optimum = env.values(q_star, stay_star)
        best = self._optimum
        goals, columns = model.goals, np.arange(len(model.goals))
        policy = model.best_moves.copy()
        if not model.rewards.terminal:  # at its destination the greedy robot stays if staying is best
            moves = policy[goals, columns]
            best_q = np.where(moves >= 0, model.q[np.maximum(moves, 0), columns], -np.inf)
            policy[goals, columns] = np.where(model.q_stay >= best_q, STAY, moves)
        learned = policy_values(env, policy)
        gap = np.where(learned <= env.stuck_value, np.inf, best - learned)
        measured = np.isfinite(self.best)
        measured[goals, columns] = False
        pairs = int(np.count_nonzero(measured))
        self.pairs = pairs
        if self.yardstick == "arrival":
            bad = measured & ~np.isfinite(gap)
        else:
            allowed = default_tolerance(model) + RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(np.where(np.isfinite(best), best, 0.0)))
            bad = measured & ~(gap <= allowed)
        return (pairs - int(np.count_nonzero(bad))) / pairs if pairs else 1.0

    def _deterministic_share(self, model: Model) -> float:
        """``check_model``'s judgement without slip, on the lengths searched once: a pair is good
        when its greedy route is a shortest one (within float rounding), or, by the arrival
        yardstick, when it arrives."""
        from qroute.checking.optimality import RELATIVE_TOLERANCE, loose_columns, route_lengths

        best = self.best
        g = len(model.goals)
        reachable = np.isfinite(best)
        pairs = int(np.count_nonzero(reachable)) - g  # every goal reaches itself: not a pair
        self.pairs = pairs
        picked = loose_columns(model, best)  # the goals with some route that is not tight
        if not len(picked) or not pairs:
            return 1.0
        best = best[:, picked]
        with np.errstate(invalid="ignore"):
            gap = route_lengths(model, picked) - best
        measured = reachable[:, picked]
        measured[model.goals[picked], np.arange(len(picked))] = False
        if self.yardstick == "arrival":
            bad = measured & ~np.isfinite(gap)
        else:
            allowed = RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(np.where(np.isfinite(best), best, 0.0)))
            bad = measured & ~(gap <= allowed)
        return (pairs - int(np.count_nonzero(bad))) / pairs

    @property
    def every_pair(self) -> bool:
        return self.columns is None

    def record(self) -> CurveRecord:
        sample: CurveSample | None = None
        if self.columns is not None:
            sample = {"goals": len(self.columns), "pairs": int(self.pairs or 0)}
        if self._unlearned and len(self._unlearned) == len(self.points):
            final = self._unlearned[-1]
            total = self.plan.layout.move_count * len(self.goals) - final
            for point, count in zip(self.points, self._unlearned, strict=True):
                point["unlearned"] = (count - final) / total if total > 0 else 0.0
        return {"points": self.points, "reference": self.reference, "yardstick": self.yardstick, "sample": sample}
