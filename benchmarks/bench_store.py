"""The model file: a route reads only its goal. Side by side in one run, each command in its own process.

    python benchmarks/bench_store.py                       # about 2 minutes (trains large-warehouse once)
    python benchmarks/bench_store.py --runs 15 --work DIR  # keep (and reuse) the models in DIR
    python benchmarks/bench_store.py --baseline /work/main # also time a qroute 0.1 checkout side by side

What it measures (medians of ``--runs`` runs, runs of the compared commands interleaved):
1. ``qroute route L9 L1`` on the guitar model against ``qroute route r1c1 r50c60`` on the all-goals
   large-warehouse model (3,410 goals, a 165 MB file), with ``python -c "import numpy"`` as the
   floor: wall time and peak resident memory of each process (``os.wait4``).
   Targets: large within 1.25x of guitar, under 100 MB.
2. ``qroute route --pairs`` of 20,000 random pairs (seeded) on large-warehouse: routes per second of
   the whole command. Target: no slower than 0.1's 22,770 routes/s.
3. A synthetic model of >= 10^5 cells x 10^3 goals, written directly with the streaming
   ``ModelWriter``: a generated grid warehouse, 1,000 goals spread over it, and for each the exact
   Q-values a living-penalty training (gamma 1) converges to, Q(s, a) = goal - 1 - dist(a's target,
   goal), from breadth-first distances (scipy.sparse.csgraph). Nothing in it is learned; it is the
   size that matters. Then ``qroute route`` on it (checked against the BFS distance).
   Targets: under 1 s and under 200 MB.
4. Rebuilding layouts from their specs (what every read of a model does), in this process.
5. ``save_model`` of the large-warehouse model: the streamed write, and the read-back check.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

LAYOUTS = ROOT / "layouts"


def timed(cmd: list[str], code_root: Path, stdin_path: Path | None = None) -> tuple[float, float, str]:
    """Run ``cmd`` with ``code_root`` as its qroute: wall seconds, peak resident MB (wait4), stdout."""
    env = dict(os.environ, PYTHONPATH=str(code_root))
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        stdin = open(stdin_path) if stdin_path else subprocess.DEVNULL
        try:
            start = time.perf_counter()
            proc = subprocess.Popen(cmd, stdin=stdin, stdout=out, stderr=err, env=env, cwd=tempfile.gettempdir())
            _, status, usage = os.wait4(proc.pid, 0)
            seconds = time.perf_counter() - start
        finally:
            if stdin_path:
                stdin.close()
        out.seek(0)
        err.seek(0)
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {err.read()[-2000:]}")
        return seconds, usage.ru_maxrss / 1024, out.read()


def qroute(*args) -> list[str]:
    return [sys.executable, "-m", "qroute", *map(str, args)]


def train(code_root: Path, layout: Path, model: Path) -> float:
    if model.exists():
        return float("nan")
    seconds, _, _ = timed(qroute("train", layout, "--model", model), code_root)
    return seconds


def median(values: list[float]) -> float:
    return statistics.median(values)


# ----------------------------------------------------------------------------------------------


def route_latency(runs: int, work: Path, roots: dict[str, Path]) -> list[dict]:
    cases = {"python -c 'import numpy'": ([sys.executable, "-c", "import numpy"], ROOT)}
    for label, root in roots.items():
        cases[f"{label}: route L9 L1 (guitar)"] = (qroute("route", "L9", "L1", "--model", work / f"{label}-guitar.npz"), root)
        cases[f"{label}: route r1c1 r50c60 (large-warehouse, all goals)"] = (
            qroute("route", "r1c1", "r50c60", "--model", work / f"{label}-large.npz"),
            root,
        )
    samples = {name: ([], []) for name in cases}
    for _ in range(runs):
        for name, (cmd, root) in cases.items():
            seconds, peak, _ = timed(cmd, root)
            samples[name][0].append(seconds)
            samples[name][1].append(peak)
    return [{"case": name, "seconds": median(t), "peak_mb": max(p)} for name, (t, p) in samples.items()]


def pairs_throughput(runs: int, work: Path, roots: dict[str, Path], count: int = 20_000) -> list[dict]:
    names = in_worker("names", str(work / "new-large.npz"))
    rng = random.Random(0)
    pairs = work / "pairs.tsv"
    pairs.write_text("".join(f"{rng.choice(names)}\t{rng.choice(names)}\n" for _ in range(count)))
    samples = {label: [] for label in roots}
    for _ in range(runs):
        for label, root in roots.items():
            seconds, peak, _ = timed(qroute("route", "--pairs", pairs, "--model", work / f"{label}-large.npz"), root)
            samples[label].append((seconds, peak))
    # the same routes? compared by their hop counts, which do not depend on how a version names stops
    hops = {
        label: [
            row.split(",")[3]
            for row in timed(qroute("route", "--pairs", pairs, "--model", work / f"{label}-large.npz", "--format", "csv"), root)[
                2
            ].splitlines()[1:]
        ]
        for label, root in roots.items()
    }
    same = len({tuple(h) for h in hops.values()}) == 1
    return [
        {
            "case": f"{label}: route --pairs ({count:,} random pairs)",
            "seconds": median([s for s, _ in v]),
            "routes_per_s": count / median([s for s, _ in v]),
            "peak_mb": max(p for _, p in v),
            "same_output": same,
        }
        for label, v in samples.items()
    ]


# ----------------------------------------------------------------------------------------------


def in_worker(name: str, *args):
    """Run ``work_<name>(*args)`` in a fresh process (this one stays small: a child's peak memory
    as wait4 reports it starts at its parent's, since it is forked from it) and return its result."""
    out = subprocess.run(
        [sys.executable, __file__, "--worker", name],
        input=json.dumps(args),
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    if out.returncode:
        raise RuntimeError(out.stderr[-3000:])
    return json.loads(out.stdout.splitlines()[-1])


def work_names(model: str) -> list[str]:
    from qroute.layouts.layout import build_layout
    from qroute.model.store import peek_model

    return list(build_layout(peek_model(model)["layout"]).names)


def synthetic_grid(min_cells: int) -> list[str]:
    sys.path.insert(0, str(HERE))
    from warehouses import floor_cells, warehouse_grid

    height = 300
    while True:
        rows = warehouse_grid(height, 2 * height)
        if floor_cells(rows) >= min_cells:
            return rows
        height += 2


def work_synthetic(path: str, cells: int, goal_count: int) -> dict:
    """The synthetic model (module docstring, item 3), streamed goal chunk by goal chunk."""
    import numpy as np
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path

    from qroute.layouts.layout import build_layout
    from qroute.mdp.environment import Rewards
    from qroute.model.store import ModelWriter, model_metadata

    started = time.perf_counter()
    layout = build_layout({"name": "synthetic-warehouse", "grid": synthetic_grid(cells)}, source="bench_store.py")
    goals = np.unique(np.linspace(0, layout.size - 1, goal_count).round().astype(np.int64))
    reversed_moves = csr_matrix((np.ones(layout.move_count), (layout.targets, layout.sources)), shape=(layout.size, layout.size))
    rewards = Rewards("living-penalty", 1.0, 1.0, 999.0, 1.0)
    options = {"method": "exact breadth-first distances (synthetic benchmark model, not learned)", "seed": 0, "goals": None}
    training = {"episodes": 0, "converged": True, "note": "Q(s,a) = goal - 1 - dist(target(a), goal), the living-penalty fixed point"}
    meta = model_metadata(layout, rewards, 0.0, options, training)
    chunk = 50
    bfs_seconds = 0.0
    with ModelWriter(path, meta, goals, layout.move_count, layout=layout) as writer:
        for first in range(0, len(goals), chunk):
            ids = goals[first : first + chunk]
            t = time.perf_counter()
            dist = shortest_path(reversed_moves, method="D", unweighted=True, indices=ids)  # (k, N): moves to each goal
            bfs_seconds += time.perf_counter() - t
            bonus = np.array([layout.goal_reward(g) for g in ids])[:, None]
            rows = (bonus - layout.distances[None, :] - dist[:, layout.targets]).astype(np.float32)
            writer.write(rows, np.zeros(len(ids), np.float32))
    write_seconds = time.perf_counter() - started
    far = (int(goals[0]), int(goals[-1]))
    hops = int(shortest_path(reversed_moves, method="D", unweighted=True, indices=[far[1]])[0, far[0]])
    return {
        "cells": layout.size,
        "moves": layout.move_count,
        "goals": len(goals),
        "bytes": os.path.getsize(path),
        "seconds": write_seconds,
        "bfs_seconds": bfs_seconds,
        "start": layout.names[far[0]],
        "goal": layout.names[far[1]],
        "hops": hops,
        "spec": layout.spec,
    }


def synthetic_route(runs: int, work: Path, synthetic: dict) -> dict:
    times, peaks = [], []
    for _ in range(runs):
        seconds, peak, out = timed(
            qroute("route", synthetic["start"], synthetic["goal"], "--model", work / "synthetic.npz", "--format", "csv"), ROOT
        )
        times.append(seconds)
        peaks.append(peak)
    hops = int(out.splitlines()[1].split(",")[3])
    return {
        "case": f"route {synthetic['start']} {synthetic['goal']} (synthetic)",
        "seconds": median(times),
        "peak_mb": max(peaks),
        "hops": hops,
        "bfs_hops": synthetic["hops"],
    }


def work_rebuild(models: dict[str, str], synthetic_spec: dict, repeats: int = 5) -> list[dict]:
    from qroute.layouts.layout import build_layout
    from qroute.model.store import peek_model

    specs = {name: peek_model(path)["layout"] for name, path in models.items()} | {"synthetic": synthetic_spec}
    rows = []
    for name, spec in specs.items():
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            layout = build_layout(spec, source=name)
            times.append(time.perf_counter() - t)
        rows.append({"case": f"build_layout({name}): {layout.size:,} cells", "seconds": median(times)})
    return rows


def work_save(work: str, repeats: int = 3) -> dict:
    from qroute.model.store import ModelFile
    from qroute.model.trained import load_model, save_model

    work = Path(work)
    model = load_model(work / "new-large.npz")
    target = work / "resaved.npz"
    saves, checks = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        save_model(model, target)
        saves.append(time.perf_counter() - t)
        t = time.perf_counter()
        with ModelFile(target) as written:
            written.verify()
        checks.append(time.perf_counter() - t)
    target.unlink()
    return {"save_seconds": median(saves), "check_seconds": median(checks), "bytes": (work / "new-large.npz").stat().st_size}


# ----------------------------------------------------------------------------------------------


def main() -> None:
    if sys.argv[1:2] == ["--worker"]:
        result = globals()[f"work_{sys.argv[2]}"](*json.loads(sys.stdin.read()))
        print(json.dumps(result))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--work", type=Path, help="keep the models here (reused when present)")
    parser.add_argument("--baseline", type=Path, help="a checkout of an older qroute to time side by side")
    parser.add_argument("--synthetic-cells", type=int, default=100_000)
    parser.add_argument("--synthetic-goals", type=int, default=1_000)
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-store-"))
    work.mkdir(parents=True, exist_ok=True)
    roots = {"new": ROOT} | ({"baseline": args.baseline.resolve()} if args.baseline else {})

    numpy_version = subprocess.run(
        [sys.executable, "-c", "import numpy; print(numpy.__version__)"], capture_output=True, text=True
    ).stdout.strip()
    print(
        f"# bench_store: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {numpy_version}, {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.2f}, {args.runs} runs each\n"
    )
    for label, root in roots.items():
        train(root, LAYOUTS / "guitar.yaml", work / f"{label}-guitar.npz")
        seconds = train(root, LAYOUTS / "large-warehouse.yaml", work / f"{label}-large.npz")
        if seconds == seconds:
            print(f"trained large-warehouse with {label}: {seconds:.1f} s whole process")

    print("\n## 1. One route: only its goal is read\n")
    print("| command | median s | peak MB |\n| --- | ---: | ---: |")
    latency = route_latency(args.runs, work, roots)
    for row in latency:
        print(f"| {row['case']} | {row['seconds']:.3f} | {row['peak_mb']:.0f} |")
    by_case = {row["case"]: row for row in latency}
    ratio = by_case["new: route r1c1 r50c60 (large-warehouse, all goals)"]["seconds"] / by_case["new: route L9 L1 (guitar)"]["seconds"]
    print(
        f"\nlarge-warehouse / guitar: {ratio:.2f}x (target <= 1.25x); "
        f"large-warehouse peak {by_case['new: route r1c1 r50c60 (large-warehouse, all goals)']['peak_mb']:.0f} MB (target < 100 MB)"
    )

    print("\n## 2. route --pairs: only the goals the pairs name are read\n")
    print("| command | median s | routes/s | peak MB |\n| --- | ---: | ---: | ---: |")
    for row in pairs_throughput(args.runs, work, roots):
        print(f"| {row['case']} | {row['seconds']:.3f} | {row['routes_per_s']:,.0f} | {row['peak_mb']:.0f} |")
    print(
        f"\n(target: at least 22,770 routes/s, 0.1's figure on a quiet machine; every pair's route as long in every version: {row['same_output']})"
    )

    print("\n## 3. A synthetic model of >= 10^5 cells x 10^3 goals\n")
    facts = work / "synthetic.json"  # with --work, a synthetic model written before is reused
    if facts.exists() and (work / "synthetic.npz").exists():
        synthetic = json.loads(facts.read_text())
    else:
        synthetic = in_worker("synthetic", str(work / "synthetic.npz"), args.synthetic_cells, args.synthetic_goals)
        facts.write_text(json.dumps(synthetic))
    print(
        f"{synthetic['cells']:,} cells, {synthetic['moves']:,} moves, {synthetic['goals']:,} goals: a {synthetic['bytes'] / 1e9:.2f} GB file, "
        f"written in {synthetic['seconds']:.1f} s ({synthetic['bfs_seconds']:.1f} s of it breadth-first search)\n"
    )
    row = synthetic_route(args.runs, work, synthetic)
    print("| command | median s | peak MB | hops | BFS hops |\n| --- | ---: | ---: | ---: | ---: |")
    print(f"| {row['case']} | {row['seconds']:.3f} | {row['peak_mb']:.0f} | {row['hops']} | {row['bfs_hops']} |")
    print("\n(targets: under 1 s and under 200 MB)")

    print("\n## 4. Rebuilding layouts from their specs (every model read does this)\n")
    models = {"guitar": str(work / "new-guitar.npz"), "large-warehouse": str(work / "new-large.npz")}
    print("| build | median s |\n| --- | ---: |")
    for row in in_worker("rebuild", models, synthetic["spec"]):
        print(f"| {row['case']} | {row['seconds']:.4f} |")

    print("\n## 5. Saving large-warehouse (in this process)\n")
    saved = in_worker("save", str(work))
    print(
        f"save_model of a {saved['bytes'] / 1e6:.0f} MB model: {saved['save_seconds']:.2f} s, of which reading it back to check "
        f"every row takes about {saved['check_seconds']:.2f} s"
    )
    if not args.work:
        for name in os.listdir(work):
            os.unlink(work / name)
        os.rmdir(work)


if __name__ == "__main__":
    main()
