"""Training goal shards on a Dask cluster (``qroute train --workers N`` / ``--scheduler ADDRESS``).

The plan's goals are cut into shards of consecutive goals, and each shard is worked on in two
Dask tasks, so that no process ever holds the routes or the Q-values of every goal:

1. **Planning.** A task searches the shard's exact shortest routes and keeps them on its worker;
   the client gathers only each shard's longest route (``RouteExtent``), from which it plans the
   training as a single process would (rewards, episode budget, sweep order).
2. **Training.** A task, on the worker that holds the shard's routes, trains the shard's goals with
   ``learning.train`` (the same code as a single-process training, which gives every goal the same
   Q-values whatever else is trained with it) and checks them against those routes.

The client takes the shards' rows in goal order, one shard at a time, and streams them into the
model file's writer: it holds about one shard of Q-values (shards that finish early wait on their
workers). The writer renames the file over the old model only once every row is in; any failure,
interruption or lost shard leaves the old model, and no temporary file (workers write nothing:
their rows travel to the client).

Dask is imported only here, and only when a cluster is asked for. A worker that dies makes Dask
run its tasks again elsewhere (up to its ``distributed.scheduler.allowed-failures``), the search of
routes it held included; past that the run fails with one line.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from qroute.checking.optimality import CheckReport
from qroute.errors import OptionError, QrouteError, ResourceError, shown
from qroute.layouts.layout import Layout
from qroute.learning import polish
from qroute.learning.plan import Plan, RouteExtent, estimate_bytes, search_routes
from qroute.learning.training import model_options, train_and_check
from qroute.mdp.exact import shortest_distances
from qroute.model.records import TrainingRecord
from qroute.model.store import ModelTarget, ModelWriter, model_metadata, signals_held

SCHEDULER_ENV = "QROUTE_SCHEDULER"
# --workers is refused above this many workers per CPU, or above one per this much available memory.
WORKERS_PER_CPU = 4
WORKER_BYTES = 256 << 20
# When every worker the run started with is gone and no shard has moved on for this long, the run
# ends in one line (Dask keeps a task bound to a dead worker's address waiting for ever).
LOST_WORKERS_SECONDS = 30.0
# Dask's own bounds while qroute uses a cluster: a task without any worker fails after this long,
# and a connection that stops answering is dropped after this long.
NO_WORKERS_TIMEOUT = "60s"
TCP_TIMEOUT = "30s"
# A shard may use at most this share of a worker's memory limit (the rest: Dask, the rows in transit).
SHARD_MEMORY_SHARE = 0.5
# Without --shard-goals, this many shards per worker at least, so that a slow shard does not leave
# the other workers idle for long at the end.
SHARDS_PER_WORKER = 2
# ... and shards of at most about this many bytes of Q-values: smaller arrays train faster per
# update, and the last shards, written while the workers wait, are small. Measured at 9,800 cells
# on 2 workers: shards of 2,450 goals (223 MB) 48 s, 1,225 goals 42 s, 613 goals (56 MB) 35 s.
SHARD_Q_BYTES = 64 << 20
# At most this many shards per worker are trained or wait to be written at once, so that finished
# shards waiting for the client (which writes them in goal order) cannot fill the workers.
SHARDS_IN_FLIGHT_PER_WORKER = 2
# The shards' routes stay on the workers from planning to training when all of them together take
# at most this share of the cluster's memory (or 1 GB if the workers have no memory limit); else
# each shard searches its routes again before its training.
ROUTES_MEMORY_SHARE = 0.1
# The client holds about this many shards' rows at once (the one being written, the one arriving
# and its copy as it is unpacked), within half of its available memory.
CLIENT_SHARD_COPIES = 3


@dataclass
class ShardResult:
    first: int  # position of its first goal in the plan's goals
    rows: np.ndarray  # (k, M) float32, goal-major as the model file stores them
    q_stay: np.ndarray  # (k,)
    training: TrainingRecord  # learning.train's training record for these goals
    check: CheckReport
    seconds: float  # on the worker: training and check
    worker: str


@dataclass
class ClusterTraining:
    training: dict  # the merged training record, as saved in the model
    check: CheckReport  # every goal's check, merged
    shards: int
    workers: int


def import_dask(option: str = "--workers"):
    """``dask.distributed``, or the one-line error naming the extra."""
    try:
        import distributed
    except ImportError:
        raise OptionError(f"{option} needs Dask: pip install 'qroute[dask]'") from None
    return distributed


def max_workers() -> int:
    """The most local workers qroute starts: ``WORKERS_PER_CPU`` per CPU it may use, and no more
    than ``WORKER_BYTES`` of available memory each (at least 1)."""
    from qroute.learning.memory import available_memory

    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    bound = WORKERS_PER_CPU * max(1, cpus)
    memory = available_memory()
    if memory is not None:
        bound = min(bound, max(1, memory // WORKER_BYTES))
    return bound


def check_cluster_options(workers: int | None, scheduler: str | None, shard_goals: int | None) -> None:
    """The cluster options refused before any work, and Dask's presence."""
    if scheduler is not None and not scheduler.strip():
        raise OptionError("--scheduler needs the address of a running Dask scheduler (such as tcp://10.0.0.5:8786), got an empty one")
    if workers is not None and scheduler:
        raise OptionError(
            "--workers starts a local cluster and --scheduler uses a running one: give one of them"
            + (f" (${SCHEDULER_ENV} is set)" if os.environ.get(SCHEDULER_ENV) else "")
        )
    if workers is not None and workers < 1:
        raise OptionError(f"--workers must be at least 1, got {workers}")
    if workers is not None and workers > max_workers():
        got = f"{workers:,}" if workers < 10**15 else f"a number of {len(str(workers))} digits"
        raise OptionError(
            f"--workers must be at most {max_workers():,} on this machine ({WORKERS_PER_CPU} per CPU, "
            f"{WORKER_BYTES / 1e6:,.0f} MB of available memory each), got {got}"
        )
    if shard_goals is not None and shard_goals < 1:
        raise OptionError(f"--shard-goals must be at least 1, got {shard_goals}")
    import_dask("--workers" if workers is not None else "--scheduler")


def shard_bounds(goal_count: int, shard_goals: int) -> list[tuple[int, int]]:
    """(first, stop) positions of consecutive shards of at most ``shard_goals`` goals."""
    return [(first, min(first + shard_goals, goal_count)) for first in range(0, goal_count, shard_goals)]


def shard_size(
    layout: Layout,
    goal_count: int,
    workers: int,
    worker_memory: int | None,
    client_memory: int | None = None,
    asked: int | None = None,
    itemsize: int = 4,
) -> int:
    """Goals per shard: ``asked`` (--shard-goals) if the shard fits a worker's memory limit and the
    client's memory, else a one-line error; by default the goals split into ``SHARDS_PER_WORKER``
    shards per worker at least, each of at most ``SHARD_Q_BYTES`` of Q-values, within
    ``SHARD_MEMORY_SHARE`` of a worker's memory and its rows within half of the client's.
    ``itemsize``: bytes a Q-value, 4 (float32) or 8 (float64)."""
    fixed = estimate_bytes(layout, 0, itemsize)
    per_goal = max(1, estimate_bytes(layout, 1, itemsize) - fixed)
    fits_worker = int((worker_memory * SHARD_MEMORY_SHARE - fixed) // per_goal) if worker_memory else None
    per_goal_client = CLIENT_SHARD_COPIES * itemsize * max(1, layout.move_count)
    fits_client = int(client_memory * 0.5 // per_goal_client) if client_memory else None
    if fits_worker is not None and fits_worker < 1:
        assert worker_memory is not None  # fits_worker is None without it
        raise ResourceError(
            f"one goal of '{layout.name}' needs about {(fixed + per_goal) / 1e6:,.0f} MB, "
            f"more than {SHARD_MEMORY_SHARE:.0%} of a worker's {worker_memory / 1e6:,.0f} MB"
        )
    if fits_client is not None and fits_client < 1:
        assert client_memory is not None  # fits_client is None without it
        raise ResourceError(
            f"one goal of '{layout.name}' has {itemsize * layout.move_count / 1e6:,.0f} MB of Q-values, more than this "
            f"machine's {client_memory / 1e6:,.0f} MB of free memory can pass on to the model file"
        )
    limits = [f for f in (fits_worker, fits_client) if f is not None]
    if asked is not None:
        size = min(asked, max(1, goal_count))
        needs, rows = fixed + per_goal * size, per_goal_client * size
        if worker_memory and needs > worker_memory:
            raise OptionError(
                f"--shard-goals {asked:,}: a shard would need about {needs / 1e6:,.0f} MB, more than a worker's "
                f"{worker_memory / 1e6:,.0f} MB memory limit; give at most {fits_worker:,} (half a worker)"
            )
        if client_memory and rows > client_memory:
            raise OptionError(
                f"--shard-goals {asked:,}: the client would hold about {rows / 1e6:,.0f} MB of a shard's rows, more than "
                f"this machine's {client_memory / 1e6:,.0f} MB of free memory; give at most {min(limits):,}"
            )
        return size
    size = max(1, math.ceil(goal_count / max(1, workers * SHARDS_PER_WORKER)))
    return min([size, max(1, SHARD_Q_BYTES // (itemsize * max(1, layout.move_count))), *limits])


@dataclass
class ShardRoutes:
    """On a worker: a shard's exact shortest routes in moves, (N, k), kept there for its training
    (None when the cluster cannot keep every shard's routes: the training searches them again)."""

    hops: np.ndarray | None
    extent: RouteExtent


def search_shard(layout: Layout, goals: np.ndarray, keep: bool) -> ShardRoutes:
    """On a worker: the shortest routes to a shard's goals (a breadth-first search in C or numpy)."""
    hops, extent = search_routes(layout, goals, phase="planning")
    return ShardRoutes(hops if keep else None, extent)


def route_extent(routes: ShardRoutes) -> RouteExtent:
    return routes.extent


def train_shard(plan: Plan, first: int, stop: int, routes: ShardRoutes) -> ShardResult:
    """On a worker: train and check the plan's goals ``first``..``stop - 1``."""
    started = time.perf_counter()
    hops = routes.hops
    if hops is None:  # not kept since planning: search again (the routes only, not their extent)
        hops = shortest_distances(plan.layout, plan.goals[first:stop], hops=True, phase="checking")
    plan = replace(plan, hops=hops)
    model, report = train_and_check(plan, columns=np.arange(first, stop), hops=hops)
    rows = np.ascontiguousarray(model.q.T)
    return ShardResult(first, rows, model.q_stay, model.training, report, time.perf_counter() - started, _worker_name())


def given(value):
    """On a worker: ``value``. Data that a task returns, unlike scattered data, is computed again
    when the worker holding it dies (Dask also trims scattered copies to one)."""
    return value


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


@contextmanager
def open_cluster(
    target: ModelTarget,
    workers: int | None = None,
    scheduler: str | None = None,
    shard_goals: int | None = None,
    client_memory: int | None = None,
) -> Iterator[Cluster]:
    """A Dask cluster for one training that will save to ``target``.

    ``workers``: start a local cluster of that many worker processes (closed on leaving, whatever
    happens); else ``scheduler`` (or ``$QROUTE_SCHEDULER``): the address of a running one, which is
    left running. ``client_memory``: this process's available memory, which bounds the shards."""
    check_cluster_options(workers, scheduler, shard_goals)
    distributed = import_dask()
    address = (scheduler or os.environ.get(SCHEDULER_ENV)) if workers is None else None
    if workers is None and not address:
        raise OptionError(f"give --workers N for a local cluster, or --scheduler ADDRESS (or ${SCHEDULER_ENV}) for a running one")
    local = client = None
    with warnings.catch_warnings():
        # Dask's warnings about its HTTP port or a large task are not the user's business
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
        warnings.filterwarnings("ignore", message="Large object of size")
        try:
            if workers is not None:
                import dask

                # silence Dask's own logging on the user's terminal; errors reach the user as one line
                dask.config.set(
                    {
                        "distributed.logging.distributed": "error",
                        "logging.distributed": "error",
                        "distributed.scheduler.no-workers-timeout": NO_WORKERS_TIMEOUT,
                    }
                )
                # a SIGTERM while the cluster starts is acted on once it is up, so that it is closed whole
                with signals_held(), _sigint_ignored():
                    try:
                        local = distributed.LocalCluster(
                            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=50
                        )
                    except (RuntimeError, OSError, TimeoutError) as exc:  # a worker killed while it started, say
                        left = "the model there was left as it was" if target.existed else "no model was saved"
                        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
                        raise ResourceError(f"the local Dask cluster did not start ({shown(reason)}); {left}") from None
                    client = distributed.Client(local)
                    # and workers that a nanny starts again after a crash ignore it too
                    client.register_plugin(_ignoring_interrupts(distributed), name="qroute-ignore-sigint")
                where = "the local Dask cluster"
            else:
                import dask

                from qroute.learning.peers import probe_scheduler

                assert address is not None  # refused above when there is neither --workers nor an address

                probe_scheduler(address)  # a peer that never answers or announces a huge message: one line, before Dask
                dask.config.set({"distributed.comm.timeouts.connect": "10s", "distributed.comm.timeouts.tcp": TCP_TIMEOUT})
                try:
                    client = distributed.Client(address, timeout="10s")
                except (OSError, TimeoutError, ValueError, TypeError) as exc:
                    raise OptionError(
                        f"cannot reach the Dask scheduler at {shown(address)}: {(str(exc).splitlines() or [type(exc).__name__])[0]}"
                    ) from None
                where = f"the Dask scheduler at {shown(address)}"
            with client:
                yield Cluster(distributed, client, target, shard_goals, client_memory, where)
        finally:
            if local is not None:
                if client is not None:
                    client.close()  # (closed already unless the start was interrupted)
                local.close()


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while a local cluster starts. The worker processes it starts inherit that,
    so a Ctrl-C at the terminal (sent to every process of the group) reaches only qroute, which
    closes them cleanly instead of each printing its own KeyboardInterrupt. (A Ctrl-C in that
    second or two is not seen; the next one is.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _ignoring_interrupts(distributed: Any):
    """A worker plugin: the worker ignores SIGINT (qroute alone acts on a Ctrl-C, and closes it)."""

    class IgnoreInterrupts(distributed.WorkerPlugin):
        def setup(self, worker):
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreInterrupts()


class Cluster:
    """A training's use of a Dask cluster: ``search`` plans the shards' routes (phase 1), ``train``
    trains them and saves the model (phase 2)."""

    def __init__(self, distributed, client, target: ModelTarget, shard_goals: int | None, client_memory: int | None, where: str):
        self._distributed, self._client, self._target = distributed, client, target
        self._shard_goals, self._client_memory = shard_goals, client_memory
        info = client.scheduler_info()["workers"]
        if not info:
            try:
                client.wait_for_workers(1, timeout=30)
            except TimeoutError:
                raise ResourceError(f"{where} has no workers: none joined within 30 s") from None
            info = client.scheduler_info()["workers"]
        self.workers = len(info)
        self._addresses = sorted(info)
        limits = [w.get("memory_limit") or 0 for w in info.values()]
        self.worker_memory = min(limits) or None
        self.cluster_memory = sum(limits) if all(limits) else None
        self._goals: np.ndarray | None = None
        self._bounds: list[tuple[int, int]] = []
        self._layouts: list = []  # one future of the layout per worker
        self._routes: list = []  # one future per shard, of its ShardRoutes on a worker
        self._shards: dict = {}  # shard number -> the future of its ShardResult, while submitted and not written
        self._tag = f"{os.getpid()}-{time.monotonic_ns()}"

    def search(self, layout: Layout, goals: np.ndarray, progress: Callable[[int, int], None] | None = None) -> RouteExtent:
        """Search every shard's shortest routes on the workers (kept there if they fit); the goals' extent."""
        size = shard_size(layout, len(goals), self.workers, self.worker_memory, self._client_memory, self._shard_goals)
        self._goals, self._bounds = goals, shard_bounds(len(goals), size)
        routes_bytes = 4 * layout.size * len(goals)
        keep = routes_bytes <= (ROUTES_MEMORY_SHARE * self.cluster_memory if self.cluster_memory else 1e9)
        with self._failures():
            self._layouts = self._copies(layout, "layout")
            self._routes = [
                self._client.submit(
                    search_shard,
                    self._layouts[i % len(self._layouts)],
                    goals[first:stop],
                    keep,
                    pure=False,
                    key=self._key("search", first, stop),
                    **self._place(i),
                )
                for i, (first, stop) in enumerate(self._bounds)
            ]
            extents = [
                self._client.submit(route_extent, routes, pure=False, key=self._key("extent", first, stop))
                for routes, (first, stop) in zip(self._routes, self._bounds)
            ]
            self._wait_all(extents, progress and (lambda: progress(sum(f.done() for f in extents), len(extents))))
            extent = RouteExtent.longest(self._client.gather(extents))
            for future in extents:
                future.release()
            return extent

    def train(
        self, plan: Plan, progress: Callable[[int, int], None] | None = None, saving: Callable[[], None] | None = None
    ) -> ClusterTraining:
        """Train the searched shards of ``plan`` and save the model to the target. ``progress(
        finished_shards, shards)``; ``saving()`` once every row is in and the file is being finished."""
        if self._goals is None or not np.array_equal(plan.goals, self._goals):
            raise ValueError("the plan's goals are not the goals searched on the cluster")
        if plan.rewards.precision == "float64" and self._bounds:  # the shards were sized at 4 bytes a value
            largest = max(stop - first for first, stop in self._bounds)
            shard_size(plan.layout, len(plan.goals), self.workers, self.worker_memory, self._client_memory, largest, itemsize=8)
        client, bounds = self._client, self._bounds
        in_flight = SHARDS_IN_FLIGHT_PER_WORKER * self.workers
        started = time.perf_counter()
        with self._failures():
            plans = self._copies(plan, "plan")
            results: list[dict] = []
            checks: list[CheckReport] = []

            def submit_more():  # keep up to in_flight shards training or waiting to be written
                for i in range(len(results), min(len(bounds), len(results) + in_flight)):
                    if i not in self._shards:
                        first, stop = bounds[i]
                        self._shards[i] = client.submit(
                            train_shard,
                            plans[i % len(plans)],
                            first,
                            stop,
                            self._routes[i],
                            pure=False,
                            key=self._key("shard", first, stop),
                            **self._place(i),
                        )

            def count_finished():  # the shards written, and those done that wait for their turn
                if progress:
                    progress(len(results) + sum(f.done() for f in self._shards.values()), len(bounds))

            submit_more()
            count_finished()
            meta = model_metadata(plan.layout, plan.rewards, plan.slip, model_options(plan), {})
            with ModelWriter(self._target, meta, plan.goals, plan.layout.move_count, layout=plan.layout) as writer:
                for i in range(len(bounds)):
                    future = self._shards[i]
                    self._wait_all([future], count_finished)
                    shard = future.result()
                    writer.write(shard.rows, shard.q_stay)
                    results.append(
                        {
                            "goals": len(shard.rows),
                            "seconds": round(shard.seconds, 4),
                            "episodes": shard.training["episodes"],
                            "converged": shard.training["converged"],
                            "history": shard.training["history"],
                            "curve": shard.training.get("curve"),
                            "polish": shard.training.get("polish"),
                            "worker": shard.worker,
                        }
                    )
                    checks.append(shard.check)
                    del self._shards[i], shard
                    future.release()
                    self._routes[i].release()
                    self._routes[i] = None
                    submit_more()
                    count_finished()
                training = merged_training(plan, results, time.perf_counter() - started)
                check = merged_check(checks)
                training["check"] = check.record()
                writer.metadata["training"] = training
                if saving:
                    saving()
            # leaving the writer checked the file and renamed it over the old model (or cleaned up and raised)
        return ClusterTraining(training, check, len(bounds), self.workers)

    def _place(self, shard: int) -> dict:
        # Shards go round the workers, a shard's training where its routes were searched, each
        # with its worker's copy of the layout and plan: Dask puts a task where its inputs are (and
        # steals work to balance), so with one copy every shard went to the worker holding it.
        # "Loose": a shard, or a copy, is computed elsewhere when its worker is gone.
        # (Not with one worker: when it dies, Dask keeps a task bound to its old address waiting even
        # after the worker that replaces it joins.)
        if len(self._addresses) < 2:
            return {}
        return {"workers": [self._addresses[shard % len(self._addresses)]], "allow_other_workers": True}

    def _copies(self, value, name: str) -> list:
        """A future of ``value`` on each worker, as the result of a task (see ``given``)."""
        return [
            self._client.submit(given, value, pure=False, key=self._key(f"{name}{w}", 0, 0), **self._place(w))
            for w in range(len(self._addresses))
        ]

    def _key(self, phase: str, first: int, stop: int) -> str:
        return f"qroute-{phase}-{first}-{stop}-{self._tag}"

    def _wait_all(self, futures: list, tick: Callable[[], None] | None) -> None:
        # Wait, then fetch: Future.result(timeout=) would start fetching a large shard again each
        # time the timeout ran out, and never finish fetching it.
        lost_since = None
        while not all(f.done() for f in futures):
            try:
                self._distributed.wait(futures, timeout=0.5)
            except self._distributed.TimeoutError:
                pass
            if tick:
                tick()
            lost_since = self._check_lost_workers(lost_since)

    def _check_lost_workers(self, lost_since: float | None) -> float | None:
        """When every worker the run started with has been gone for ``LOST_WORKERS_SECONDS``, the
        run's one-line error (tasks placed on them would wait for ever, even for their successors)."""
        try:
            alive = set(self._client.scheduler_info()["workers"])
        except Exception:
            return lost_since
        if len(self._addresses) < 2 or alive & set(self._addresses):  # (one worker: its tasks are not bound to it)
            return None
        now = time.monotonic()
        if lost_since is None:
            return now
        if now - lost_since >= LOST_WORKERS_SECONDS:
            left = "the model there was left as it was" if self._target.existed else "no model was saved"
            raise ResourceError(
                f"every Dask worker the run started with died, and the cluster did not go on within {LOST_WORKERS_SECONDS:g} s; {left}"
            )
        return lost_since

    @contextmanager
    def _failures(self) -> Iterator[None]:
        """A failure on the cluster as one line; the futures cancelled."""
        try:
            yield
        except BaseException as exc:
            live = [f for f in [*self._routes, *self._shards.values()] if f is not None]
            if live:  # (not those already released: Dask's scheduler asserts on cancelling a key nobody wants)
                self._client.cancel(live)
            if isinstance(exc, (QrouteError, KeyboardInterrupt)):
                raise
            left = "the model there was left as it was" if self._target.existed else "no model was saved"
            if isinstance(exc, self._distributed.KilledWorker):
                raise ResourceError(
                    f"a Dask worker died while {_shard_of(exc)}, more often than the cluster retries a shard; {left}"
                ) from None
            first_line = str(exc).splitlines()[0] if str(exc) else ""
            if "cancel" in type(exc).__name__.lower():
                raise ResourceError(f"the Dask cluster dropped a shard ({shown(first_line)}); {left}") from None
            raise ResourceError(f"a shard failed on the Dask cluster ({type(exc).__name__}: {shown(first_line)}); {left}") from None


def _shard_of(exc) -> str:
    """What the task named in a KilledWorker was doing, from its key."""
    key = str(exc.args[0]) if exc.args else ""
    parts = key.split("-")
    if len(parts) >= 4 and parts[2].isdigit() and parts[3].isdigit():
        if parts[1].startswith(("layout", "plan")):
            return "holding the training's plan"
        doing = "training" if parts[1] == "shard" else "searching the routes of"
        return f"{doing} the shard of goals {parts[2]}..{int(parts[3]) - 1}"
    return "working on a shard"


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
        "curve": shards[slowest].get("curve"),
        "slowest_shard": slowest,
        "shards": [{k: s[k] for k in ("goals", "seconds", "episodes", "converged", "worker")} for s in shards],
    } | polish.merged_record([s.get("polish") for s in shards])


def merged_check(reports: list[CheckReport], worst: int = 5) -> CheckReport:
    """The check of every shard's goals as one report."""
    pairs = [p for r in reports for p in r.worst_pairs]
    pairs.sort(key=lambda p: -math.inf if p[2] is None else -p[2])
    never = any(r.worst_gap is None for r in reports)
    worst_gap = None if never else max((cast(float, r.worst_gap) for r in reports), default=0.0)  # none is None
    return CheckReport(
        sum(r.pairs for r in reports),
        sum(r.optimal for r in reports),
        sum(r.unreachable for r in reports),
        worst_gap,
        pairs[:worst],
        reports[0].measure if reports else "hops",
        reports[0].yardstick if reports else "shortest",
        sum(r.never_arrive for r in reports),
    )
