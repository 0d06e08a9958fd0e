"""qroute against its peers, side by side in one run: wall time to 100% shortest routes, peak memory.

    pip install '.[bench]'            # scipy and pymdptoolbox
    python benchmarks/bench.py        # writes benchmarks/results.md and prints it
    python benchmarks/bench.py --quick

Peers, each measured in its own fresh process (so peak memory is its own):
- qroute: the trainer in-process (plan, train, check), and the whole ``qroute train`` command.
- seed: the tutorial's loop as the seed describes it: dense N x N reward and Q matrices, one goal
  per training, each iteration a random location and a random allowed move, the TD update.
- mdp-q: pymdptoolbox's QLearning (one goal per run), mdp-vi: its ValueIteration (one goal per run).
- bfs: exact breadth-first search, scipy.sparse.csgraph, all goals: the floor, not learning.
A peer that would take hours is run on a few goals and extrapolated per goal; the table says so.
Shortest-route shares are checked against BFS distances: a policy is right for a (start, goal) pair
when its move from every location goes one hop closer to the goal.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from warehouses import write_layout  # noqa: E402

# ----------------------------------------------------------------------------------------------
# Workers: each runs in its own process and prints one JSON line.


def _load(path: str):
    from qroute.layouts.layout import load_layout

    return load_layout(path)


def _bfs_hops(layout, goals):
    from qroute.mdp.exact import shortest_distances

    return shortest_distances(layout, np.asarray(goals), hops=True)


def _policy_share(layout, next_of, dist):
    """Share of (start, goal) pairs, start != goal and connected, whose policy is a shortest route.

    ``next_of``: (N, G) next location under the policy. Right for the pair when every location on
    its way goes exactly one hop closer; checked by pointer doubling.
    """
    n, g = dist.shape
    cols = np.arange(g)
    at_goal = dist == 0
    nxt = np.where(next_of >= 0, next_of, 0)
    tight = (next_of >= 0) & (dist[nxt, cols] == dist - 1)
    ok = tight | at_goal
    pointer = np.where(at_goal | (next_of < 0), np.arange(n)[:, None], nxt)
    for _ in range(int(math.ceil(math.log2(max(n, 2))))):
        ok = ok & ok[pointer, cols]
        pointer = pointer[pointer, cols]
    pairs = np.isfinite(dist) & ~at_goal
    return float((ok & pairs).sum() / max(pairs.sum(), 1))


def work_qroute(path: str, goals: int | None) -> dict:
    from qroute.checking.optimality import check_model
    from qroute.learning.plan import TrainingOptions, plan_training
    from qroute.learning.training import train

    layout = _load(path)
    names = None
    if goals is not None and goals < layout.size:
        pick = np.random.default_rng(0).choice(layout.size, goals, replace=False)
        names = tuple(layout.names[i] for i in pick)
    start = time.perf_counter()
    plan = plan_training(layout, TrainingOptions(goals=names))
    model = train(plan)
    seconds = time.perf_counter() - start
    quality = check_model(model)
    return {
        "seconds": seconds,
        "share": quality.optimal_fraction,
        "goals": len(plan.goals),
        "episodes": model.training["episodes"],
        "cells": layout.size,
        "moves": layout.move_count,
        "rewards": plan.rewards.scheme,
    }


def work_seed(path: str, goals: int, cap_seconds: float, literal: bool) -> dict:
    """The tutorial's loop, one destination at a time, until its greedy routes are all shortest.

    ``literal``: as the tutorial writes it, a Python loop over the reward row for the playable
    moves and np.random.choice; otherwise the same algorithm with numpy doing each row at once.
    """
    layout = _load(path)
    n = layout.size
    rng = np.random.default_rng(0)
    picks = rng.choice(n, goals, replace=False)
    dist_all = _bfs_hops(layout, picks)
    per_goal, shares, iterations = [], [], []
    base = np.zeros((n, n))
    base[layout.sources, layout.targets] = 1.0
    np.random.seed(0)
    for k, goal in enumerate(picks):
        R = base.copy()
        R[goal, goal] = 999.0
        Q = np.zeros((n, n))
        alpha, gamma = 0.9, 0.75
        start = time.perf_counter()
        it, share = 0, 0.0
        while True:
            for _ in range(2000):
                if literal:
                    current_state = np.random.randint(0, n)
                    playable_actions = []
                    for j in range(n):
                        if R[current_state, j] > 0:
                            playable_actions.append(j)
                    next_state = np.random.choice(playable_actions)
                    TD = R[current_state, next_state] + gamma * Q[next_state, np.argmax(Q[next_state,])] - Q[current_state, next_state]
                    Q[current_state, next_state] = Q[current_state, next_state] + alpha * TD
                else:
                    s = rng.integers(n)
                    playable = np.flatnonzero(R[s] > 0)
                    a = playable[rng.integers(len(playable))]
                    Q[s, a] += alpha * (R[s, a] + gamma * Q[a].max() - Q[s, a])
            it += 2000
            nxt = Q.argmax(axis=1)[:, None]  # the seed reads routes with argmax over all locations
            share = _policy_share(layout, nxt, dist_all[:, k : k + 1])
            if share >= 1.0 or time.perf_counter() - start > cap_seconds:
                break
        per_goal.append(time.perf_counter() - start)
        shares.append(share)
        iterations.append(it)
    return {
        "seconds_per_goal": statistics.mean(per_goal),
        "share": statistics.mean(shares),
        "goals_run": goals,
        "iterations_per_goal": statistics.mean(iterations),
        "capped": any(s < 1.0 for s in shares),
    }


def _mdp_arrays(layout, goal: int, sparse: bool):
    """The layout as an MDP for pymdptoolbox: action j is a location's j-th move (or staying put),
    reward -1 per step, the goal absorbing with reward 0."""
    import scipy.sparse as sp

    n = layout.size
    actions = int(layout.degrees.max())
    P, R = [], np.full((n, actions), -1.0)
    for j in range(actions):
        has = layout.degrees > j
        to = np.arange(n)
        to[has] = layout.targets[layout.indptr[:-1][has] + j]
        to[goal] = goal
        matrix = sp.csr_matrix((np.ones(n), (np.arange(n), to)), shape=(n, n))
        P.append(matrix if sparse else matrix.toarray())
    R[goal] = 0.0
    return P, R


def _mdp_next(layout, policy, goal):
    nxt = np.array([layout.targets[layout.indptr[s] + a] if a < layout.degrees[s] else -1 for s, a in enumerate(policy)])
    nxt[goal] = goal
    return nxt[:, None]


def work_mdp(path: str, goals: int, kind: str, cap_seconds: float) -> dict:
    import mdptoolbox.mdp as mdp

    layout = _load(path)
    rng = np.random.default_rng(0)
    picks = rng.choice(layout.size, goals, replace=False)
    dist = _bfs_hops(layout, picks)
    per_goal, shares, iterations = [], [], []
    for k, goal in enumerate(picks):
        start = time.perf_counter()
        if kind == "vi":
            P, R = _mdp_arrays(layout, int(goal), sparse=True)
            solver = mdp.ValueIteration(P, R, 0.99, epsilon=1e-6, max_iter=100_000)
            solver.run()
            share = _policy_share(layout, _mdp_next(layout, solver.policy, goal), dist[:, k : k + 1])
            iterations.append(solver.iter)
        else:
            P, R = _mdp_arrays(layout, int(goal), sparse=False)
            np.random.seed(0)
            n_iter, share = 10_000, 0.0
            while True:
                run_started = time.perf_counter()
                solver = mdp.QLearning(P, R, 0.99, n_iter=n_iter)
                solver.run()
                share = _policy_share(layout, _mdp_next(layout, solver.policy, goal), dist[:, k : k + 1])
                next_run = 4 * (time.perf_counter() - run_started)
                if share >= 1.0 or time.perf_counter() - start + next_run > cap_seconds:
                    break
                n_iter *= 4
            iterations.append(n_iter)
        per_goal.append(time.perf_counter() - start)
        shares.append(share)
    return {
        "seconds_per_goal": statistics.mean(per_goal),
        "share": statistics.mean(shares),
        "goals_run": goals,
        "iterations_per_goal": statistics.mean(iterations),
        "capped": any(s < 1.0 for s in shares),
    }


def work_bfs(path: str, goals: int | None) -> dict:
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    layout = _load(path)
    n = layout.size
    picks = np.arange(n) if goals is None or goals >= n else np.random.default_rng(0).choice(n, goals, replace=False)
    start = time.perf_counter()
    graph = sp.csr_matrix((np.ones(layout.move_count), layout.targets, layout.indptr), shape=(n, n))
    shortest_path(graph.T.tocsr(), method="D", unweighted=True, indices=picks)
    return {"seconds": time.perf_counter() - start, "share": 1.0, "goals": len(picks)}


def worker(argv: list[str]) -> None:
    kind, path = argv[0], argv[1]
    args = json.loads(argv[2])
    result = {"qroute": work_qroute, "seed": work_seed, "mdp": work_mdp, "bfs": work_bfs}[kind](path, **args)
    result["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(result))


def run_worker(worker_name: str, path: str, **args) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--worker", worker_name, path, json.dumps(args)], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _timed(cmd: list[str], stdin: str | None = None) -> tuple[float, float, int, str]:
    """Run a command; its wall time, its own peak memory (MB, from wait4), exit code and stderr."""
    with tempfile.TemporaryFile("w+") as err, tempfile.TemporaryFile("w+") as inp:
        if stdin is not None:
            inp.write(stdin)
            inp.seek(0)
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdin=inp, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        return seconds, usage.ru_maxrss / 1024, proc.returncode, err.read()


def run_process(path: str, goals: list[str] | None = None, repeats: int = 3) -> dict:
    """The whole ``qroute train`` command, wall time and peak memory, median of ``repeats``."""
    times, peaks = [], []
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "qroute", "train", path, "--model", os.path.join(tmp, "m.npz")]
        for g in goals or []:
            cmd += ["--goal", g]
        for _ in range(repeats):
            seconds, peak_mb, code, stderr = _timed(cmd)
            if code:
                raise RuntimeError(stderr)
            times.append(seconds)
            peaks.append(peak_mb)
        summary = [line for line in stderr.splitlines() if line.startswith("shortest routes")]
    return {"seconds": statistics.median(times), "peak_mb": max(peaks), "summary": summary[0] if summary else ""}


def batch_routes(path: str, count: int) -> dict:
    """``qroute route --pairs -`` throughput on ``count`` random pairs (model trained on 20 goals)."""
    layout = _load(path)
    rng = np.random.default_rng(1)
    goals = [layout.names[i] for i in rng.choice(layout.size, 20, replace=False)]
    with tempfile.TemporaryDirectory() as tmp:
        model = os.path.join(tmp, "m.npz")
        cmd = [sys.executable, "-m", "qroute", "train", path, "--model", model]
        for g in goals:
            cmd += ["--goal", g]
        subprocess.run(cmd, capture_output=True, check=True)
        lines = "".join(f"{layout.names[rng.integers(layout.size)]}\t{goals[rng.integers(len(goals))]}\n" for _ in range(count))
        check = subprocess.run(
            [sys.executable, "-m", "qroute", "route", "--pairs", "-", "--model", model], input=lines, capture_output=True, text=True
        )
        assert check.returncode == 0 and len(check.stdout.splitlines()) == count, check.stderr
        results = {}
        for fmt in ("text", "json"):
            runs = [
                _timed([sys.executable, "-m", "qroute", "route", "--pairs", "-", "--model", model, "--format", fmt], lines)[0]
                for _ in range(3)
            ]
            results[fmt] = statistics.median(runs)
        startup = statistics.median(_timed([sys.executable, "-m", "qroute", "route", "L1", "--model", os.devnull])[0] for _ in range(3))
    return {
        "routes": count,
        "seconds": results["text"],
        "per_second": count / results["text"],
        "json_per_second": count / results["json"],
        "startup": startup,
        "beyond_startup": count / max(results["text"] - startup, 1e-9),
    }


# ----------------------------------------------------------------------------------------------


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy

    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {numpy.__version__}, {platform.system()} {platform.machine()}"


def fmt_seconds(s: float) -> str:
    if s >= 3600:
        return f"{s / 3600:.1f} h"
    if s >= 60:
        return f"{s / 60:.1f} min"
    return f"{s:.3g} s"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer and smaller cases")
    parser.add_argument("--out", default=str(HERE / "results.md"))
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="qroute-bench-"))
    cases = [
        ("guitar (shipped)", str(ROOT / "layouts/guitar.yaml"), None),
        ("small-warehouse (shipped)", str(ROOT / "layouts/small-warehouse.yaml"), None),
        ("cross-dock.map (shipped)", str(ROOT / "layouts/cross-dock.map"), None),
    ]
    sizes = (100, 600) if args.quick else (100, 600, 2500, 10000)
    for cells in sizes:
        path = tmp / f"warehouse-{cells}.yaml"
        write_layout(path, cells)
        cases.append((f"generated ~{cells:,}", str(path), 50 if cells >= 10000 else None))
    if not args.quick:
        cases.append(("large-warehouse (shipped)", str(ROOT / "layouts/large-warehouse.yaml"), None))

    rows = []
    for label, path, goals in cases:
        layout = _load(path)
        n = layout.size
        g = n if goals is None else goals
        print(f"{label}: {n} cells, {g} goals", file=sys.stderr, flush=True)
        q = run_worker("qroute", path, goals=goals)
        names = None
        if goals is not None:
            pick = np.random.default_rng(0).choice(n, goals, replace=False)
            names = [layout.names[i] for i in pick]
        proc = run_process(path, names, repeats=1 if n > 5000 and goals is None else 3)
        bfs = run_worker("bfs", path, goals=goals)
        peers = {}
        seed_goals = min(g, 9 if n <= 100 else (3 if n <= 800 else 1))
        if n <= 3500:
            peers["seed"] = run_worker("seed", path, goals=seed_goals, cap_seconds=300.0 if n > 800 else 120.0, literal=True)
            peers["seed-numpy"] = run_worker("seed", path, goals=seed_goals, cap_seconds=300.0 if n > 800 else 120.0, literal=False)
        peers["mdp-vi"] = run_worker("mdp", path, goals=min(g, 3 if n <= 3500 else 1), kind="vi", cap_seconds=60.0)
        if n <= 800:
            peers["mdp-q"] = run_worker("mdp", path, goals=min(g, 2 if n > 100 else 3), kind="q", cap_seconds=60.0)
        rows.append((label, n, layout.move_count, g, q, proc, bfs, peers))
        print(
            f"  qroute {q['seconds']:.3f} s share {q['share']:.4f}; process {proc['seconds']:.3f} s; "
            + ", ".join(f"{k} {v['seconds_per_goal']:.3g} s/goal share {v['share']:.3f}" for k, v in peers.items()),
            file=sys.stderr,
            flush=True,
        )

    batch = batch_routes(str(ROOT / "layouts/large-warehouse.yaml"), 20_000 if not args.quick else 5_000)

    lines = [
        "# qroute benchmark",
        "",
        f"Machine: {machine()}.",
        f"Run: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, `python benchmarks/bench.py{' --quick' if args.quick else ''}`.",
        "",
    ]
    lines += [
        "Wall time to 100% shortest routes for all goals listed (share reached when a peer never got there), "
        "peak memory of the process, and each peer's time as a multiple of qroute's trainer. "
        "`qroute train` is the whole command: Python start-up, imports, loading, training, the check, saving. "
        "Peers marked * ran on a few goals and are extrapolated per goal to all of them.",
        "",
    ]
    lines += [
        "| layout | cells | moves | goals | qroute trainer | qroute train (process) | seed loop (tutorial code) | seed loop (numpy rows) | pymdptoolbox QLearning | pymdptoolbox ValueIteration | BFS (scipy) |",
        "| --- | ---: | ---: | ---: | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for label, n, m, g, q, proc, bfs, peers in rows:
        base = q["seconds"]

        def peer(name):
            if name not in peers:
                return "not run (would take hours; see notes)"
            p = peers[name]
            total = p["seconds_per_goal"] * g
            star = "*" if p["goals_run"] < g else ""
            share = f", {100 * p['share']:.1f}% shortest" + (" (capped)" if p["capped"] else "") if p["share"] < 1.0 else ""
            return f"{fmt_seconds(total)}{star} ({total / base:,.0f}x){share}, {p['iterations_per_goal']:,.0f} iterations/goal, {p['peak_mb']:.0f} MB"

        lines.append(
            f"| {label} | {n:,} | {m:,} | {g:,} | {fmt_seconds(base)}, {100 * q['share']:.1f}% shortest, {q['episodes']} episodes, {q['peak_mb']:.0f} MB "
            f"| {fmt_seconds(proc['seconds'])}, {proc['peak_mb']:.0f} MB | {peer('seed')} | {peer('seed-numpy')} | {peer('mdp-q')} | {peer('mdp-vi')} "
            f"| {fmt_seconds(bfs['seconds'])} ({bfs['seconds'] / base:.2g}x), {bfs['peak_mb']:.0f} MB |"
        )
    lines += [
        "",
        f"Batch routing, large-warehouse (20 trained goals): {batch['routes']:,} random pairs through `qroute route --pairs -` "
        f"in {batch['seconds']:.2f} s: {batch['per_second']:,.0f} routes/s for the whole command (text), "
        f"{batch['json_per_second']:,.0f} routes/s with `--format json`; the command's start-up and model load "
        f"(a failing `qroute route` on no model) takes {batch['startup']:.2f} s, so {batch['beyond_startup']:,.0f} routes/s beyond it.",
        "",
    ]
    lines += [
        "Notes:",
        "- seed loop: the tutorial's algorithm (dense N x N matrices, 999 on the goal's diagonal, alpha 0.9, gamma 0.75, "
        "each iteration a random location and a random allowed move, routes read by argmax over all locations), "
        "checked every 2,000 iterations, capped per goal; it needs one training per goal, so its total is per-goal time x goals. "
        "'tutorial code' is written as the tutorial writes it (a Python loop over the reward row for the playable moves, "
        "np.random.choice); 'numpy rows' is the same algorithm with numpy doing each row at once.",
        "- pymdptoolbox: one MDP per goal (action j = the location's j-th move, -1 per step, goal absorbing, discount 0.99). "
        "QLearning is run with 10,000 iterations, then 4x more until its policy is all shortest or the cap; "
        "ValueIteration to epsilon 1e-6 on sparse matrices.",
        "- Peers not run at a size: the seed's dense matrices and pymdptoolbox's QLearning, whose every step scans a dense row, "
        "grow with cells squared per goal; their per-goal times at the sizes run show the trend.",
        "",
    ]
    text = "\n".join(lines)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2:])
    else:
        main()
