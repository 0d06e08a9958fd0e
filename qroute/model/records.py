"""The records a model keeps besides its Q-values: the options it was trained with and what the
training did. They travel in the model file's metadata as JSON objects, so they are typed dicts:
the type checker knows every key, the file format stays as it is, and the store's validator
(``store.meta``) says which values each key may hold. A key may be missing in a file written by
another version, so every key is optional to a reader."""

from __future__ import annotations

from typing import TypedDict


class AskedOptions(TypedDict, total=False):
    """The ``qroute train`` options the user gave, as given (a key is there only when its option
    was): advice to train again repeats them (``model.advice``). ``rewards`` and the numbers are
    the training options that a plan otherwise chooses from the layout; the rest say how the
    layout was read (``moves``, ``slip_to``, ``passable``, ``blocked``) and where the goals came
    from (``scenarios``, the scenario file as given, and its ``buckets``)."""

    alpha: float
    gamma: float
    epsilon: float
    decay: float
    rewards: str
    slip: float
    moves: int
    slip_to: str
    passable: str
    blocked: str
    scenarios: str
    buckets: list[int]
    goal_reward: float
    living_penalty: float
    move_reward: float
    precision: str


class ModelOptions(TypedDict, total=False):
    """What the user asked for, with the defaults the plan chose filled in (``learning.training.model_options``)."""

    method: str
    alpha: float | None
    gamma: float | None
    episodes: int | None
    epsilon: float | None
    explore: str
    temperature: float
    decay: float | None
    seed: int
    rewards: str | None
    slip: float | None
    alpha_decay: bool
    goals: list[str] | None
    asked: AskedOptions  # missing in models written before qroute recorded it


class ChunkRecord(TypedDict, total=False):
    """A run of episodes in the convergence history (``qroute.progress.Chunk`` as saved)."""

    first: int
    last: int
    td_error: float
    policy_changed: float
    optimal_share: float | None


class CurvePointRecord(TypedDict, total=False):
    """One point of the learning curve (``learning.curve``): after episode ``episode``."""

    episode: int
    td_error: float  # the largest |TD error| of learned values since the previous point (no jumps from the floor value)
    optimal_share: float | None  # at a chunk's end: share of the measured pairs good by the yardstick; else None
    unlearned: float  # trainings from the floor value: share of the values still at it (of those that leave it)


class CurveReference(TypedDict):
    """The episode the TD error is shown relative to: the first whose updates changed a learned value."""

    episode: int
    td_error: float


class CurveSample(TypedDict):
    """The pairs the optimal share is measured on, when not every trained pair: every start of some goals."""

    goals: int
    pairs: int


class CurveRecord(TypedDict, total=False):
    """The learning curve ``train --curve`` draws (``learning.curve.CurveRecorder.record``)."""

    points: list[CurvePointRecord]
    reference: CurveReference | None  # None: no learned value ever changed (nothing to scale by)
    yardstick: str  # what the share counts: "shortest", "optimal" (under slip) or "arrival" (SARSA)
    sample: CurveSample | None  # None: the share counts every trained pair


class CheckRecord(TypedDict, total=False):
    """The check made after training (``checking.optimality.CheckReport.record``)."""

    pairs: int
    optimal: int
    unreachable: int
    measure: str
    yardstick: str  # what counted as a pass: "shortest", "optimal" (under slip) or "arrival"
    never_arrive: int  # trained pairs whose greedy route never arrives


class ShardRecord(TypedDict, total=False):
    """One goal shard of a training on a Dask cluster."""

    goals: int
    seconds: float
    episodes: int
    converged: bool
    history: list[ChunkRecord]
    curve: CurveRecord
    worker: str


class PolishRecord(TypedDict):
    """Extra episodes of a default training under slip for the goals that failed check at the
    budget's end (``learning.polish``): how many ran, for how many goals, and how many still fail."""

    episodes: int
    goals: int
    failing: int


class TrainingRecord(TypedDict, total=False):
    """What a training did (``learning.training.train``; merged over shards by ``learning.cluster``)."""

    episodes: int | None
    budget: int | None
    converged: bool
    seconds: float | None
    longest_route: int | None
    history: list[ChunkRecord]
    curve: CurveRecord
    check: CheckRecord
    polish: PolishRecord  # Q-learning under slip without --episodes only
    shards: list[ShardRecord]
    slowest_shard: int
