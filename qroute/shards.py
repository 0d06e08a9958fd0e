"""Training goal shards on a Dask cluster (``qroute train --workers N`` / ``--scheduler ADDRESS``).

The plan is made once, by the client. The plan's goals are cut into shards of consecutive goals;
each shard is one Dask task that trains its goals with ``learning.train`` (the same code as a
single-process training, which gives every goal the same Q-values whatever else is trained with
it) and checks them against the exact optimum. The client takes the shards' rows in goal order,
one shard at a time, and streams them into the model file's writer: it never holds more than one
shard of Q-values (shards that finish early wait on their workers). The writer renames the file
over the old model only once every row is in; any failure, interruption or lost shard leaves the
old model, and no temporary file (workers write nothing: their rows travel to the client).

Dask is imported only here, and only when a cluster is asked for. A worker that dies makes Dask
run its shard again elsewhere (up to its ``distributed.scheduler.allowed-failures``); past that the
run fails with one line.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from qroute.errors import OptionError, QrouteError, ResourceError, shown
from qroute.learning import Plan, estimate_bytes, model_options, train
from qroute.optimality import CheckReport, check_model
from qroute.store import ModelTarget, ModelWriter, model_metadata

SCHEDULER_ENV = "QROUTE_SCHEDULER"
# A shard may use at most this share of a worker's memory limit (the rest: Dask, the rows in transit).
SHARD_MEMORY_SHARE = 0.5
# Without --shard-goals, this many shards per worker at least, so that a slow shard does not leave
# the other workers idle for long at the end.
SHARDS_PER_WORKER = 2


@dataclass
class ShardResult:
    first: int                 # position of its first goal in the plan's goals
    rows: np.ndarray           # (k, M) float32, goal-major as the model file stores them
    q_stay: np.ndarray         # (k,)
    training: dict             # learning.train's training record for these goals
    check: CheckReport
    seconds: float             # on the worker: training and check
    worker: str


@dataclass
class ClusterTraining:
    training: dict             # the merged training record, as saved in the model
    check: CheckReport         # every goal's check, merged
    shards: int
    workers: int


def import_dask(option: str = "--workers"):
    """``dask.distributed``, or the one-line error naming the extra."""
    try:
        import distributed
    except ImportError:
        raise OptionError(f"{option} needs Dask: pip install 'qroute[dask]'") from None
    return distributed


def check_cluster_options(workers: int | None, scheduler: str | None, shard_goals: int | None) -> None:
    """The cluster options refused before any work, and Dask's presence."""
    if workers is not None and scheduler:
        raise OptionError("--workers starts a local cluster and --scheduler uses a running one: give one of them"
                          + (f" (${SCHEDULER_ENV} is set)" if os.environ.get(SCHEDULER_ENV) else ""))
    if workers is not None and workers < 1:
        raise OptionError(f"--workers must be at least 1, got {workers}")
    if shard_goals is not None and shard_goals < 1:
        raise OptionError(f"--shard-goals must be at least 1, got {shard_goals}")
    import_dask("--workers" if workers is not None else "--scheduler")


def shard_bounds(goal_count: int, shard_goals: int) -> list[tuple[int, int]]:
    """(first, stop) positions of consecutive shards of at most ``shard_goals`` goals."""
    return [(first, min(first + shard_goals, goal_count)) for first in range(0, goal_count, shard_goals)]


def default_shard_goals(plan: Plan, workers: int, worker_memory: int | None) -> int:
    """Goals per shard when --shard-goals is not given: the goals split into ``SHARDS_PER_WORKER``
    shards per worker, but no more than fit in ``SHARD_MEMORY_SHARE`` of a worker's memory."""
    goals = len(plan.goals)
    size = max(1, math.ceil(goals / max(1, workers * SHARDS_PER_WORKER)))
    if worker_memory:
        fixed = estimate_bytes(plan.layout, 0)
        per_goal = max(1, estimate_bytes(plan.layout, 1) - fixed)
        fits = int((worker_memory * SHARD_MEMORY_SHARE - fixed) // per_goal)
        if fits < 1:
            raise ResourceError(f"one goal of '{plan.layout.name}' needs about {(fixed + per_goal) / 1e6:,.0f} MB, "
                                f"more than {SHARD_MEMORY_SHARE:.0%} of a worker's {worker_memory / 1e6:,.0f} MB")
        size = min(size, fits)
    return size


def train_shard(plan: Plan, first: int, stop: int) -> ShardResult:
    """On a worker: train and check the plan's goals ``first``..``stop - 1``. The shard searches
    its goals' shortest routes itself (a breadth-first search in C, small beside the training)
    rather than receive them: the client need not keep them, nor send (N, G) of them."""
    from qroute.exact import shortest_distances

    started = time.perf_counter()
    hops = shortest_distances(plan.layout, plan.goals[first:stop], hops=True, phase="checking")
    plan = replace(plan, hops=hops)
    model = train(plan, columns=np.arange(first, stop))
    report = check_model(model, hops=hops)
    rows = np.ascontiguousarray(model.q.T)
    return ShardResult(first, rows, model.q_stay, model.training, report, time.perf_counter() - started, _worker_name())


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def train_on_cluster(plan: Plan, target: ModelTarget, workers: int | None = None, scheduler: str | None = None,
                     shard_goals: int | None = None, progress: Callable[[int, int], None] | None = None) -> ClusterTraining:
    """Train the plan in shards on a cluster and save the model to ``target``.

    ``workers``: start a local cluster of that many worker processes for this run (closed after
    it, whatever happens); else ``scheduler`` (or ``$QROUTE_SCHEDULER``): the address of a running
    one. ``progress(finished_shards, shards)``. The plan's ``hops`` are dropped (set to None) to
    keep the client's memory to about one shard."""
    check_cluster_options(workers, scheduler, shard_goals)
    distributed = import_dask()
    address = (scheduler or os.environ.get(SCHEDULER_ENV)) if workers is None else None
    if workers is None and not address:
        raise OptionError(f"give --workers N for a local cluster, or --scheduler ADDRESS (or ${SCHEDULER_ENV}) for a running one")
    cluster = None
    try:
        if workers is not None:
            import dask

            # silence Dask's own logging on the user's terminal; errors reach the user as one line
            dask.config.set({"distributed.logging.distributed": "error", "logging.distributed": "error"})
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=50)
            client = distributed.Client(cluster)
        else:
            try:
                client = distributed.Client(address, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise OptionError(f"cannot reach the Dask scheduler at {shown(address)}: {(str(exc).splitlines() or [type(exc).__name__])[0]}") from None
        with client:
            return _run(distributed, client, plan, target, shard_goals, progress)
    finally:
        if cluster is not None:
            cluster.close()


def _run(distributed, client, plan: Plan, target: ModelTarget, shard_goals: int | None, progress) -> ClusterTraining:
    info = client.scheduler_info()["workers"]
    if not info:
        client.wait_for_workers(1, timeout=30)
        info = client.scheduler_info()["workers"]
    worker_memory = min((w.get("memory_limit") or 0 for w in info.values()), default=0) or None
    size = shard_goals or default_shard_goals(plan, len(info), worker_memory)
    bounds = shard_bounds(len(plan.goals), size)
    plan.hops = None  # (N, G): the largest thing the client holds; the shards search their own
    base = client.scatter(plan, broadcast=True)
    futures = [client.submit(train_shard, base, first, stop, pure=False,
                             key=f"qroute-shard-{first}-{stop}-{os.getpid()}-{time.monotonic_ns()}")
               for first, stop in bounds]
    results: list[dict] = []
    if progress:
        progress(0, len(bounds))

    def count_finished():  # the shards written, and those done that wait for their turn
        if progress:
            progress(len(results) + sum(f.done() for f in futures[len(results):]), len(bounds))

    checks: list[CheckReport] = []
    started = time.perf_counter()
    try:
        writer = None
        for future in futures:
            while True:
                try:
                    shard = future.result(timeout=0.5)
                    break
                except distributed.TimeoutError:
                    count_finished()
            if writer is None:
                meta = model_metadata(plan.layout, plan.rewards, plan.slip, model_options(plan), {})
                writer = ModelWriter(target, meta, plan.goals, plan.layout.move_count, layout=plan.layout).__enter__()
            writer.write(shard.rows, shard.q_stay)
            results.append({"goals": len(shard.rows), "seconds": round(shard.seconds, 4), "episodes": shard.training["episodes"],
                            "converged": shard.training["converged"], "history": shard.training["history"], "worker": shard.worker})
            checks.append(shard.check)
            future.release()
            del shard
            count_finished()
        training = merged_training(plan, results, time.perf_counter() - started)
        check = merged_check(checks)
        training["check"] = {"pairs": check.pairs, "optimal": check.optimal, "unreachable": check.unreachable, "measure": check.measure}
        writer.metadata["training"] = training
        finishing, writer = writer, None
        finishing.__exit__(None, None, None)  # checks the file, renames it over the old model (or cleans up and raises)
    except BaseException as exc:
        if writer is not None:
            writer.__exit__(type(exc), exc, None)  # removes the temporary file, keeps the old model
        for future in futures:
            future.cancel()
        if isinstance(exc, (QrouteError, KeyboardInterrupt)):
            raise
        left = "the model there was left as it was" if target.existed else "no model was saved"
        if isinstance(exc, distributed.KilledWorker):
            raise ResourceError(f"a Dask worker died while training {_shard_of(exc)}, more often than the cluster retries a shard; {left}") from None
        first_line = str(exc).splitlines()[0] if str(exc) else ""
        raise ResourceError(f"a shard failed on the Dask cluster ({type(exc).__name__}: {shown(first_line)}); {left}") from None
    return ClusterTraining(training, check, len(bounds), len(info))


def _shard_of(exc) -> str:
    key = str(exc.args[0]) if exc.args else ""
    parts = key.split("-")
    return f"the shard of goals {parts[2]}..{int(parts[3]) - 1}" if len(parts) >= 4 and parts[2].isdigit() and parts[3].isdigit() else "a shard"


def merged_training(plan: Plan, shards: list[dict], seconds: float) -> dict:
    """One training record for the model: the slowest shard's episodes and convergence history,
    and every shard's goals, time, episodes and convergence."""
    slowest = max(range(len(shards)), key=lambda i: (shards[i]["episodes"], shards[i]["seconds"]))
    return {
        "episodes": shards[slowest]["episodes"],
        "budget": plan.budget if plan.options.method != "value-iteration" else None,
        "converged": all(s["converged"] for s in shards),
        "seconds": round(seconds, 4),
        "longest_route": plan.longest_route,
        "history": shards[slowest]["history"],
        "slowest_shard": slowest,
        "shards": [{k: s[k] for k in ("goals", "seconds", "episodes", "converged", "worker")} for s in shards],
    }


def merged_check(reports: list[CheckReport], worst: int = 5) -> CheckReport:
    """The check of every shard's goals as one report."""
    pairs = [p for r in reports for p in r.worst_pairs]
    pairs.sort(key=lambda p: -math.inf if p[2] is None else -p[2])
    never = any(r.worst_gap is None for r in reports)
    worst_gap = None if never else max((r.worst_gap for r in reports), default=0.0)
    return CheckReport(sum(r.pairs for r in reports), sum(r.optimal for r in reports), sum(r.unreachable for r in reports),
                       worst_gap, pairs[:worst], reports[0].measure if reports else "hops")
