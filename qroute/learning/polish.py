"""Polishing a default Q-learning training under slip: the goals that fail check learn on.

Under slip a training without ``--episodes`` runs a fixed budget (TD errors never vanish when
outcomes are random), and the Q-values it ends with carry the sampling noise of its last episodes.
Where two moves' exact values are close (a near-tie of about a move's reward), that noise can
put the greedy move on the wrong side, and ``check`` fails the pair. So at the budget's end the
trained goals are judged exactly as ``check`` judges them (``qroute.checking.optimality``: the
optimal yardstick against value iteration, the default tolerance), and the goals with a failing
pair, and only those (each goal is a column of its own), train on in rounds of
``budget // ROUNDS`` episodes: every move tried by ``POLISH_ROBOTS`` robots, their targets averaged,
with alpha still falling by the budget's schedule (``training.step_size``, further episodes). After
each round its goals are judged again, and those that pass stop learning. At most ``budget`` more
episodes run; the goals still failing then are left as they are (``qroute train`` warns).

The extra episodes are numbered on from the budget, their slips drawn from the training's own
generator after the budget's draws, for every move whatever the goals: a goal polishes the same
alone, in a shard, or beside other goals. A training whose goals all pass at its budget's end is
not touched: its model is the one the budget gave.

SARSA is judged by arrival and is not polished (under slip its default trainings arrive on every
shipped layout; its targets are sampled next actions, not this module's max).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from qroute.checking.optimality import CheckReport, judge_model
from qroute.learning.plan import Plan
from qroute.mdp.environment import Environment
from qroute.model.records import PolishRecord
from qroute.model.trained import Model
from qroute.progress import Chunk, ProgressReport

# Robots per move in a polishing episode: four times the late phase's 32, half its noise per update.
POLISH_ROBOTS = 128
# Rounds the extra episodes come in at most: a round is this share of the budget, and at most
# the budget runs again.
ROUNDS = 12
# The TD targets computed at once (robots x moves x goals): robots are taken in batches below this.
BATCH_VALUES = 1 << 22


def applies(plan: Plan) -> bool:
    """Whether a training is polished: Q-learning under slip, sized from the layout (no --episodes)."""
    return plan.auto_stop and plan.slip > 0 and plan.options.method == "q-learning"


@dataclass
class Polished:
    """What polishing did: the extra episodes, the goals polished and those still failing, one
    history chunk per round, and the check of the whole model when nothing needed polishing."""

    episodes: int = 0
    goals: int = 0
    failing: int = 0
    history: list[Chunk] = field(default_factory=list)
    report: CheckReport | None = None
    q: np.ndarray | None = None  # the polished Q-values of every goal; None: not polished
    q_stay: np.ndarray | None = None

    def record(self) -> PolishRecord:
        return {"episodes": self.episodes, "goals": self.goals, "failing": self.failing}


def polish(
    plan: Plan,
    model: Model,
    rng: np.random.Generator,
    environment: Callable[[np.ndarray], Environment],
    step_size: Callable[[int], float],
    hops: np.ndarray | None = None,
    progress: Callable[[ProgressReport], None] | None = None,
) -> Polished:
    """Judge ``model`` (trained for ``plan.budget`` episodes) and polish its failing goals (into
    copies of its Q-values, ``Polished.q``). ``environment(goals)``: the environment of some of the
    model's goals (the floor value of the whole training); ``step_size(episode)``: alpha."""
    report, failing = judge_model(model, hops=hops, progress=progress)
    active = np.flatnonzero(failing)
    done = Polished(goals=len(active), failing=len(active), report=None if len(active) else report)
    if not len(active):
        return done
    done.q, done.q_stay = model.q.copy(), model.q_stay.copy()
    layout = model.layout
    cap = plan.budget
    round_length = max(1, plan.budget // ROUNDS)
    episode = plan.budget
    while len(active) and done.episodes < cap:
        env = environment(model.goals[active])
        q = done.q[:, active]  # copies: the goals' columns
        q_stay = done.q_stay[active]
        before = env.moves.best_moves(q)
        batch = max(1, min(POLISH_ROBOTS, BATCH_VALUES // max(1, q.size)))
        batches = [batch] * (POLISH_ROBOTS // batch) + ([POLISH_ROBOTS % batch] if POLISH_ROBOTS % batch else [])
        tried = np.tile(np.arange(layout.move_count), batch)  # each move by each robot of a batch
        first, last = episode + 1, episode + min(round_length, cap - done.episodes)
        td = 0.0
        for episode in range(first, last + 1):
            alpha = env.dtype(step_size(episode))
            v = env.values(q, q_stay)
            delta = np.zeros_like(q)
            for robots in batches:  # a batch of robots at once, each trying every move
                made = env.executed(tried[: robots * len(q)], rng)
                target = env.td_targets(made, v[layout.targets[made]])
                delta += target.reshape(robots, len(q), -1).sum(axis=0, dtype=env.dtype)
            delta /= POLISH_ROBOTS
            delta -= q
            if episode == last and delta.size:
                td = float(np.abs(delta).max())
            delta *= alpha
            q += delta
            if not env.rewards.terminal:
                q_stay += alpha * (env.stay_targets(v) - q_stay)
        done.episodes += last - first + 1
        done.q[:, active] = q
        done.q_stay[active] = q_stay
        # the share of every goal's greedy moves, as the budget's chunks count them
        changed = float(np.count_nonzero(env.moves.best_moves(q) != before)) / max(1, layout.size * len(model.goals))
        part = Model(layout, model.goals[active], q, q_stay, model.rewards, model.slip, model.options, {}, environment=env)
        _, still = judge_model(part, hops=None if hops is None else hops[:, active])
        active = active[still]
        done.failing = len(active)
        done.history.append(Chunk(first, last, td, changed, None))
        if progress:
            progress(ProgressReport(done.episodes, cap, done.history[-1], phase="polishing", unit="episodes"))
    return done


def merged_record(records: list[PolishRecord | None]) -> dict[str, PolishRecord]:
    """``{"polish": ...}`` for a training of goal shards (``learning.cluster``), {} when none was
    polished: every shard's extra episodes are numbered alike, so the longest run is the training's."""
    shards = [r for r in records if r is not None]
    if not shards:
        return {}
    return {
        "polish": {
            "episodes": max(r["episodes"] for r in shards),
            "goals": sum(r["goals"] for r in shards),
            "failing": sum(r["failing"] for r in shards),
        }
    }
