"""Planning a fleet: the model's guidance, the exact lower bounds, and the LaCAM* search."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from qroute.fleet.guidance import Guidance
from qroute.fleet.instance import Instance
from qroute.fleet.lacam import Lacam, SearchResult
from qroute.fleet.rules import Metrics, metrics

SOLVER = "qroute-lacam*"
# After its first plan LaCAM* goes on for this many more configurations (small instances: to the
# proof of optimality); then, if time is left, large neighbourhood search improves the plan.
LACAM_WORK_AFTER_FIRST = 50_000  # configurations x robots


LNS_ROUNDS_PER_ROBOT = 100  # the improvement's budget: the same seed gives the same plan when it is spent


def lacam_nodes_after_first(robots: int) -> int:
    return max(200, LACAM_WORK_AFTER_FIRST // max(1, robots))


@dataclass
class FleetPlan:
    instance: Instance
    search: SearchResult
    metrics: Metrics | None  # of the best plan, None without one
    seed: int
    time_limit: float
    guidance_seconds: float  # reading the goals' rows from the model
    total_seconds: float

    @property
    def plan(self) -> np.ndarray | None:
        return self.search.plan

    @property
    def solved(self) -> bool:
        return self.search.plan is not None


def refine(instance: Instance, guide: Guidance, result: SearchResult, search: Lacam, deadline: float, started: float, on_plan) -> None:
    """Improve ``result.plan`` in place (LNS) until ``deadline`` or Ctrl-C, noting each better plan."""
    from qroute.fleet.refine import Refiner

    steps = [guide.steps(int(g)) for g in instance.goals.tolist()]
    refiner = Refiner(instance.layout, instance.goals, steps, search.rng, search.cand)

    def better(plan: np.ndarray) -> None:
        result.plan = plan
        result.improvements.append((time.perf_counter() - started, metrics(plan, instance.goals).sum_of_loss))
        if on_plan is not None:
            on_plan(result)

    assert result.plan is not None  # plan_fleet refines only a found plan
    try:
        refiner.run(result.plan, deadline, on_better=better, rounds=LNS_ROUNDS_PER_ROBOT * len(instance.robots))
        result.finished = refiner.finished
    except KeyboardInterrupt:
        result.interrupted = True
    result.seconds = time.perf_counter() - started


def guidance_for(model, instance: Instance) -> tuple[Guidance, np.ndarray, np.ndarray]:
    """The guidance, its stacked rank rows for the instance's goals, and each robot's row."""
    guidance = Guidance(model)
    ranks, columns = guidance.table(instance.goals)
    return guidance, ranks, columns


def plan_fleet(
    model,
    instance: Instance,
    time_limit: float,
    seed: int,
    on_plan=None,
    guidance: tuple | None = None,
    improve_seconds: float | None = None,
) -> FleetPlan:
    """Plan ``instance`` (validated) with LaCAM* for at most ``time_limit`` seconds.
    ``on_plan(search_result)`` hears of every better plan; ``improve_seconds`` (benchmarks) ends the
    improvement that long after the first plan, if the time limit has not ended it before."""
    started = time.perf_counter()
    guide, ranks, columns = guidance if guidance is not None else guidance_for(model, instance)
    steps = np.array([guide.steps(int(r.goal))[r.start] for r in instance.robots], dtype=np.int64)
    guidance_seconds = time.perf_counter() - started
    assert instance.goal_distances is not None  # set by validate: plan_fleet takes a validated instance
    bound_goals, dist = instance.goal_distances
    bounds = np.where(np.isfinite(dist), dist, 0).astype(np.int32)
    bound_columns = np.searchsorted(bound_goals, instance.goals)
    rng = np.random.default_rng(seed)
    distinct = np.unique(instance.goals)
    steps_table = np.stack([np.minimum(guide.steps(int(g)), 1 << 30).astype(np.int32) for g in distinct.tolist()])
    search = Lacam(instance.layout, instance.starts, instance.goals, ranks, columns, bounds, bound_columns, steps, rng, steps_table)
    deadline = started + time_limit
    result = search.search(
        deadline, on_plan=on_plan, nodes_after_first=lacam_nodes_after_first(len(instance.robots)), improve_seconds=improve_seconds
    )
    if result.deadline is not None:
        deadline = result.deadline
    if result.plan is not None and not (result.optimal or result.interrupted) and time.perf_counter() < deadline:
        refine(instance, guide, result, search, deadline, started, on_plan)
    found = metrics(result.plan, instance.goals) if result.plan is not None else None
    return FleetPlan(instance, result, found, seed, time_limit, guidance_seconds, time.perf_counter() - started)
