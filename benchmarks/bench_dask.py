"""Benchmark: all goals of a generated warehouse, one process against ``--workers 2`` (issue 11).

Side by side in one run, as a user runs them: ``qroute train W.yaml`` and ``qroute train W.yaml
--workers 2``, whole processes. Prints the wall times and their ratio, the client's peak resident
memory (polled every 50 ms; the Dask workers are separate processes and reported apart), checks
that the two model files hold the same Q-values, and prints a sizing table for 10^4, 10^5 and 10^6
cells from the measured cost per Q-value update.

    python benchmarks/bench_dask.py [CELLS]        # default 10,000 cells
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from warehouses import write_layout  # noqa: E402

from qroute.layouts.layout import load_layout  # noqa: E402
from qroute.learning.cluster import SHARD_MEMORY_SHARE  # noqa: E402
from qroute.learning.plan import default_episodes, estimate_bytes  # noqa: E402
from qroute.model.trained import open_model  # noqa: E402


def run(args: list[str]) -> tuple[float, int, int]:
    """Wall seconds, the client's peak RSS and the workers' largest peak RSS (bytes) of ``qroute ARGS``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    started = time.perf_counter()
    child = subprocess.Popen(
        [sys.executable, "-m", "qroute", *args], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    client = psutil.Process(child.pid)
    client_peak = worker_peak = 0
    while child.poll() is None:
        try:
            client_peak = max(client_peak, client.memory_info().rss)
            for worker in client.children(recursive=True):
                worker_peak = max(worker_peak, worker.memory_info().rss)
        except psutil.Error:
            pass
        time.sleep(0.05)
    seconds = time.perf_counter() - started
    if child.returncode != 0:
        raise SystemExit(f"qroute {' '.join(args)} failed: {child.stderr.read()}")
    return seconds, client_peak, worker_peak


def main() -> None:
    cells = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    with tempfile.TemporaryDirectory() as tmp:
        layout_path = Path(tmp) / "warehouse.yaml"
        floor = write_layout(layout_path, cells)
        layout = load_layout(layout_path)
        one, two = Path(tmp) / "one.npz", Path(tmp) / "two.npz"
        t1, rss1, _ = run(["train", str(layout_path), "--model", str(one), "-q"])
        t2, rss2, worker_rss = run(["train", str(layout_path), "--model", str(two), "--workers", "2", "-q"])
        with open_model(one) as a, open_model(two) as b:
            same = bool(np.array_equal(a.goals, b.goals)) and all(
                np.array_equal(a.q_columns(np.arange(i, min(i + 256, len(a.goals)))), b.q_columns(np.arange(i, min(i + 256, len(b.goals)))))
                for i in range(0, len(a.goals), 256)
            )
            training = a.training
            shards = b.training.get("shards", [])
        goals = len(a.goals)
        updates = training["episodes"] * layout.move_count * goals
        cost = training["seconds"] / updates
        print(
            f"machine: {os.cpu_count()} cores, {psutil.virtual_memory().total / 1e9:.0f} GB; generated warehouse, {floor:,} cells, "
            f"{layout.move_count:,} moves, all {goals:,} goals, {training['episodes']} episodes"
        )
        print("| run | whole process | client peak RSS | worker peak RSS |")
        print("| --- | --- | --- | --- |")
        print(f"| one process | {t1:.1f} s | {rss1 / 1e6:,.0f} MB | - |")
        print(f"| --workers 2 ({len(shards)} shards) | {t2:.1f} s | {rss2 / 1e6:,.0f} MB | {worker_rss / 1e6:,.0f} MB |")
        print(f"speed-up {t1 / t2:.2f}x (target >= 1.6x); same Q-values: {same}")
        shard_cost = sum(s["seconds"] for s in shards) / updates
        print(
            f"training cost: {cost * 1e9:.2f} ns per Q-value update in one process ({updates:,} updates in {training['seconds']:.1f} s); "
            f"{shard_cost * 1e9:.2f} ns in the shards (their seconds summed, training and check)"
        )
        print()
        print_sizing(
            shard_cost,
            training["episodes"],
            layout.size,
            layout.move_count / layout.size,
            training["longest_route"] / math.sqrt(layout.size),
        )


def print_sizing(cost: float, episodes: int, cells: int, moves_per_cell: float, longest_per_root: float) -> None:
    """The sizing table for 10^4, 10^5 and 10^6 cells from a measured cost per Q-value update."""
    print(
        f"Sizing from {cost * 1e9:.2f} ns per update (the shards', measured here at {cells:,} cells; it grows with the layout, "
        f"so the times below are lower bounds), {episodes} episodes as measured here, and 8 GB workers, a shard in half of one:"
    )
    print()
    print(
        "| cells | moves | memory per goal | goals per 8 GB worker | workers for all goals at once | model file, all goals "
        "| training on them | on 16 workers | on 16 workers, the whole episode budget |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for n in (10**4, 10**5, 10**6):
        m = int(n * moves_per_cell)
        site = SimpleNamespace(size=n, move_count=m)
        fixed = estimate_bytes(site, 0)
        per_goal = estimate_bytes(site, 1) - fixed
        fits = int((8e9 * SHARD_MEMORY_SHARE - fixed) // per_goal)
        workers = math.ceil(n / max(1, fits))
        budget = default_episodes(int(longest_per_root * math.sqrt(n)), 0.9, 1.0, 0.0)
        work = cost * m * n  # seconds of one episode, all goals, one worker
        print(
            f"| {n:,} | {m:,} | {per_goal / 1e6:.2f} MB | {fits:,} | {workers:,} | {_bytes(4 * m * n)} | {_duration(work * episodes / workers)} "
            f"| {_duration(work * episodes / 16)} | {_duration(work * budget / 16)} ({budget:,} episodes) |"
        )


def _bytes(n: float) -> str:
    return f"{n / 1e12:.1f} TB" if n >= 1e12 else f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.0f} MB"


def _duration(seconds: float) -> str:
    if seconds < 10:
        return f"{seconds:.1f} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


if __name__ == "__main__":
    main()
