"""The one path from a layout to a saved model: plan, train (here or in goal shards on a Dask
cluster), check, record the check in the model, save. ``qroute train`` and ``qroute.train`` both
take it.

Saving goes through the model store (``qroute.model.store``): the old model stays whole until the
new one is complete, and an interruption (Ctrl-C, SIGTERM) becomes an ``Interrupted`` error that
says whether the model was replaced.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from qroute.checking.optimality import CheckReport
from qroute.layouts.layout import Layout
from qroute.learning import training
from qroute.learning.plan import Plan, TrainingOptions, goal_ids, plan_training
from qroute.model.store import ModelTarget, interruption_error, interrupts_raised, peek_model
from qroute.model.trained import Model, open_model, save_model
from qroute.progress import ProgressReport

if TYPE_CHECKING:
    from qroute.learning.cluster import ClusterTraining

Progress = Callable[[ProgressReport], None]


@dataclass(frozen=True)
class ClusterSpec:
    """Where goal shards train: a local cluster of ``workers`` processes, or the running cluster at
    ``scheduler``; ``shard_goals`` goals a shard (None: sized from the workers' memory)."""

    workers: int | None = None
    scheduler: str | None = None
    shard_goals: int | None = None


@dataclass
class TrainingRun:
    """A finished training: the saved model, its check, the metadata of the model it replaced (None
    if there was none), the seconds from the end of planning to the saved model, and the cluster's
    run when it trained on one."""

    model: Model
    check: CheckReport
    replaced: dict[str, Any] | None
    seconds: float
    cluster: ClusterTraining | None = None


def train_and_save(
    layout: Layout,
    options: TrainingOptions,
    target: ModelTarget,
    *,
    memory: int | None = None,
    cluster: ClusterSpec | None = None,
    progress: Progress | None = None,
    announce: Callable[[Plan], None] | None = None,
) -> TrainingRun:
    """Plan, train, check and save to ``target``; ``announce`` is called with the plan before training.

    ``memory``: the bytes this process may use (``learning.memory.available_memory``), for the
    check before anything large is built; on a cluster each shard must fit its worker instead."""
    try:
        with interrupts_raised():  # SIGTERM cleans up like Ctrl-C (and closes a local cluster)
            if cluster is not None:
                return _train_on_cluster(layout, options, target, cluster, memory, progress, announce)
            plan = plan_training(layout, options, memory_limit=memory, progress=progress)
            if announce is not None:
                announce(plan)
            return _train_here(plan, target, progress)
    except KeyboardInterrupt as stop:
        raise interruption_error(stop, target) from None  # says whether the model was replaced


def _report(progress: Progress | None, phase: str, done: int = 0, total: int | None = None, unit: str | None = None) -> None:
    if progress is not None:
        progress(ProgressReport(done, total, phase=phase, unit=unit))


def _train_here(plan: Plan, target: ModelTarget, progress: Progress | None) -> TrainingRun:
    started = time.perf_counter()
    learning = plan.options.method != "value-iteration"
    if learning:
        _report(progress, "training", 0, plan.budget)
    trained, quality = training.train_and_check(plan, progress=progress, hops=plan.hops)
    if learning and "polish" not in trained.training:  # (a judged training ran its budget, then checked)
        ran = trained.training.get("episodes") or 0
        _report(progress, "training", ran, ran)  # an early stop ends the bar where it stopped
    trained.training["check"] = quality.record()
    replaced = peek_model(target.path) if target.existed else None
    _report(progress, "saving the model")
    save_model(trained, target)
    return TrainingRun(trained, quality, replaced, time.perf_counter() - started)


def _train_on_cluster(
    layout: Layout,
    options: TrainingOptions,
    target: ModelTarget,
    spec: ClusterSpec,
    memory: int | None,
    progress: Progress | None,
    announce: Callable[[Plan], None] | None,
) -> TrainingRun:
    """Plan and train in goal shards on a Dask cluster, which saves the model."""
    from qroute.learning.cluster import open_cluster

    options.check()  # mistakes in the options and goals before a cluster is started
    goal_ids(layout, options.goals)
    replaced = peek_model(target.path) if target.existed else None
    _report(progress, "starting the Dask cluster" if spec.workers is not None else "connecting to the Dask cluster")
    with open_cluster(target, spec.workers, spec.scheduler, spec.shard_goals, client_memory=memory) as cluster:

        def searched(done: int, total: int) -> None:
            _report(progress, "planning", done, total, "shards")

        # the client holds no training-sized memory: each shard must fit its worker instead
        plan = plan_training(layout, options, search=lambda goals: cluster.search(layout, goals, searched))
        if announce is not None:
            announce(plan)
        started = time.perf_counter()
        run = cluster.train(
            plan,
            progress=lambda done, total: _report(progress, "training", done, total, "shards"),
            saving=lambda: _report(progress, "saving the model"),
        )
        seconds = time.perf_counter() - started
    with open_model(target.path) as trained:  # the saved model's record; no Q-values are read
        pass
    return TrainingRun(trained, run.check, replaced, seconds, run)
