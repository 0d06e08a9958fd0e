"""The public Python API, re-exported by ``qroute`` itself (see ``qroute.__all__``).

Names in, names out: locations are given and returned by name, arrays come with the names of
their rows. Errors are the exception types the command line reports (``qroute.errors``), with
messages that do not assume a command line.

    >>> import qroute
    >>> layout = qroute.load_layout("layouts/guitar.yaml")
    >>> model = qroute.train(layout, alpha=0.9, gamma=0.75)
    >>> qroute.route(model, "L9", "L1").names
    ['L9', 'L8', 'L5', 'L2', 'L1']
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from qroute.checking.montecarlo import TripStats, run_trips
from qroute.checking.optimality import CheckReport, check_model
from qroute.errors import OptionError, TrainingWarning
from qroute.layouts.layout import Layout
from qroute.layouts.layout import load_layout as _load_layout
from qroute.learning import training
from qroute.learning.pipeline import ClusterSpec, train_and_save
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.model.store import model_target
from qroute.model.trained import Model
from qroute.model.trained import open_model as _open_model
from qroute.progress import ProgressReport
from qroute.routing.routes import plan_route

__all__ = ["Route", "check", "load_layout", "open_model", "route", "simulate", "train"]


def load_layout(
    path: str | os.PathLike,
    *,
    moves: int | None = None,
    slip_to: str | None = None,
    passable: str = "",
    blocked: str = "",
    goal_reward: float | None = None,
    living_penalty: float | None = None,
    move_reward: float | None = None,
) -> Layout:
    """A YAML layout (graph or grid) or a MovingAI ``.map`` file, validated. ``moves``: 4 or 8 per
    grid cell; ``slip_to``: ``"sides"`` or ``"others"``; ``passable``/``blocked``: map characters
    read as floor or blocked; ``goal_reward``, ``living_penalty``, ``move_reward``: the layout's
    rewards replaced (as the CLI's options of the same names)."""
    both = sorted(set(passable) & set(blocked))
    if both:
        raise OptionError(f"map character '{both[0]}' is given both as passable and as blocked")
    legend = {c: "floor" for c in passable} | {c: "blocked" for c in blocked}
    given = {"goal": goal_reward, "living_penalty": living_penalty, "move": move_reward}
    rewards = {key: value for key, value in given.items() if value is not None}
    return _load_layout(path, legend or None, moves=moves, slip_to=slip_to, rewards=rewards or None)


def open_model(path: str | os.PathLike) -> Model:
    """A saved model, read goal by goal as it is used (the file is checked on opening)."""
    return _open_model(path)


def train(
    layout: Layout,
    *,
    method: str = "q-learning",
    alpha: float | None = None,
    gamma: float | None = None,
    episodes: int | None = None,
    epsilon: float | None = None,
    explore: str = "epsilon",
    temperature: float = 1.0,
    decay: float | None = None,
    seed: int = 0,
    goals: Sequence[str] | None = None,
    rewards: str | None = None,
    slip: float | None = None,
    precision: str = "auto",
    save_to: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    shard_goals: int | None = None,
    progress: Callable[[ProgressReport], None] | None = None,
) -> Model:
    """Train a model on ``layout`` with the options of ``qroute train`` (None: the same defaults),
    check it against the exact optimum (``model.training["check"]``) and return it.

    ``save_to`` also saves it there, as ``qroute train --model`` does; training on a Dask cluster
    (``workers`` or ``scheduler``, the ``dask`` extra) needs ``save_to``, since the shards are
    written straight into that file. ``precision``: the Q-values' dtype, "auto" (float32 unless
    float32 cannot hold the layout's values, then float64), "float32" or "float64".

    Where ``qroute train`` would print a warning (a goal the layout cuts off, pairs whose routes
    are not optimal or never arrive), this issues a ``qroute.TrainingWarning`` with the same text."""
    options = TrainingOptions(
        method=method,
        alpha=alpha,
        gamma=gamma,
        episodes=episodes,
        epsilon=epsilon,
        explore=explore,
        temperature=temperature,
        decay=decay,
        seed=seed,
        rewards=rewards,
        slip=slip,
        goals=tuple(goals) if goals is not None else None,
        precision=precision,
    )
    on_cluster = workers is not None or scheduler is not None
    if on_cluster or save_to is not None:
        if save_to is None:
            raise OptionError("training on a Dask cluster writes the model as it goes: give save_to, a path for the model")
        cluster = None
        if on_cluster:
            from qroute.learning.cluster import check_cluster_options

            check_cluster_options(workers, scheduler, shard_goals)
            cluster = ClusterSpec(workers, scheduler, shard_goals)
        plans: list = []
        run = train_and_save(layout, options, model_target(save_to), cluster=cluster, progress=progress, announce=plans.append)
        _warn_before(plans[0])
        _warn_after(run.check, run.model, episodes)
        return _open_model(save_to) if on_cluster else run.model
    plan = plan_training(layout, options, progress=progress)
    _warn_before(plan)
    model, quality = training.train_and_check(plan, progress=progress, hops=plan.hops)
    model.training["check"] = quality.record()
    _warn_after(quality, model, episodes)
    return model


def _warn_before(plan) -> None:
    """The plan's warnings (a hazard that cuts a goal off, ...), as ``qroute train`` prints them."""
    for text in plan.warnings:
        warnings.warn(text, TrainingWarning, stacklevel=3)


def _warn_after(quality: CheckReport, model: Model, episodes: int | None) -> None:
    """``qroute train``'s warning when trained pairs are off the check's yardstick."""
    from qroute.output import reports

    if episodes is not None:
        text = reports.undertrained_warning(quality, episodes)
    else:
        text = reports.default_training_warning(quality, model, "->")
    if text:
        warnings.warn(text, TrainingWarning, stacklevel=3)


@dataclass(frozen=True)
class Route:
    """A learned route: its stops by name (start first, goal last), its moves and its length."""

    names: list[str]
    hops: int
    distance: float

    def __str__(self) -> str:
        return " -> ".join(self.names)


def route(model: Model, start: str, goal: str | None = None, via: Sequence[str] = ()) -> Route:
    """The learned route from ``start`` through each of ``via`` in order to ``goal`` (default: the
    layout's top-priority location). Raises ``RouteError`` where the model gives no route."""
    layout = model.layout
    if goal is None:
        if layout.top_priority is None:
            raise OptionError(f"no goal given, and layout '{layout.name}' sets no priorities, so there is no default destination")
        target = layout.top_priority
    else:
        target = layout.index(goal)
    found = plan_route(model, layout.index(start), target, tuple(layout.index(v) for v in via))
    return Route([layout.names[s] for s in found.stops], found.hops, float(found.distance))


def check(model: Model, *, tolerance: float | None = None, worst: int = 5) -> CheckReport:
    """Compare the learned route of every trained pair with the exact optimum, as ``qroute check``."""
    return check_model(model, worst=worst, tolerance=tolerance)


def simulate(model: Model, start: str, goal: str, *, trips: int = 1000, seed: int = 0, max_steps: int | None = None) -> TripStats:
    """Monte Carlo trips from ``start`` to ``goal`` under the model's slip, as ``qroute simulate``."""
    layout = model.layout
    origin, target = layout.index(start), layout.index(goal)
    cap = max_steps or max(1000, 20 * layout.size)
    return run_trips(model, origin, target, trips, np.random.default_rng(seed), cap).stats
