"""qroute fleet --lifelong on instances of the League of Robot Runners' 2023 random-map kind:
tasks finished, tasks per step, planning time per step (median, max), late steps, conflicts.

    python benchmarks/bench_lifelong.py                    # 100 robots x 500 steps, 400 robots x 1,000 steps
    python benchmarks/bench_lifelong.py --runs 100:500 200:500 --errands 2
    python benchmarks/bench_lifelong.py --rotation          # forward / turn / wait
    python benchmarks/bench_lifelong.py --planner-seeds 0 1 2 3   # one instance, four planner seeds
    python benchmarks/bench_lifelong.py --runs 100:500 --warehouse   # and 1,000 robots on ~40,000 floor cells

The map: MovingAI's random-32-32-20 (819 floor cells, the competition's random map) from
../shared/maps/mapf when there, else a generated 32 x 32 map with 20% obstacles (its largest
connected part kept). Each run: seeded random distinct start cells and 10,000 random tasks of
``--errands`` cells each, written as the competition's problem JSON, .agents and .tasks files; the
model is trained once for every floor cell (``qroute train MAP --passable E``), then the run goes
in-process (qroute.fleet.lifelong.simulate) under round robin, and every plan is checked against
the fleet rules (and, with rotation, the heading rules). Per step: wall time (median, max) and the
process's CPU time (max), the figure to read on a shared machine. The targets are 75% of the best
published counts (1,741 tasks with 100 robots in 500 steps; 7,432 with 400 robots in 1,000 steps).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "maps" / "mapf"
BEST = {(100, 500): 1741, (400, 1000): 7432}


def random_map(seed: int) -> list[str]:
    import numpy as np
    from scipy.ndimage import label

    rng = np.random.default_rng(seed)
    free = rng.random((32, 32)) >= 0.2
    labels, _ = label(free)
    biggest = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    return ["".join("." if labels[r, c] == biggest else "@" for c in range(32)) for r in range(32)]


def the_map(tmp: Path) -> Path:
    path = SHARED / "random-32-32-20.map"
    if path.exists():
        return path
    rows = random_map(2)
    path = tmp / "random-32-32-20.map"
    path.write_text("type octile\nheight 32\nwidth 32\nmap\n" + "\n".join(rows) + "\n")
    return path


def warehouse(tmp: Path, height: int, width: int) -> Path:
    """A narrow-aisle warehouse: rows of 10 x 2 shelving blocks, one-cell aisles between rows,
    one-cell gaps between blocks, an open border."""
    rows = [["."] * width for _ in range(height)]
    for top in range(3, height - 3, 3):
        for left in range(6, width - 16, 11):
            for r in (top, top + 1):
                if r < height - 3:
                    for c in range(left, left + 10):
                        rows[r][c] = "@"
    path = tmp / f"warehouse-{height}-{width}.map"
    path.write_text(f"type octile\nheight {height}\nwidth {width}\nmap\n" + "\n".join("".join(r) for r in rows) + "\n")
    return path


def warehouse_run(tmp: Path, height: int, width: int, robots: int, steps: int, picks: int, seed: int) -> None:
    """1,000 robots on a large warehouse: the model trained for ``picks`` task cells only (--goal)."""
    import numpy as np

    from qroute.fleet.lifelong.files import read_problem
    from qroute.fleet.lifelong.simulate import simulate
    from qroute.fleet.rules import Rules
    from qroute.model.trained import open_model

    map_path = warehouse(tmp, height, width)
    rows = map_path.read_text().split("\n")[4 : 4 + height]
    free = [r * width + c for r in range(height) for c in range(width) if rows[r][c] == "."]
    rng = np.random.default_rng(seed)
    starts = rng.choice(free, robots, replace=False)
    cells = rng.choice(free, picks, replace=False)
    tasks = rng.choice(cells, 20_000)
    (tmp / "wh.agents").write_text(f"{robots}\n" + "".join(f"{s}\n" for s in starts))
    (tmp / "wh.tasks").write_text("20000\n" + "".join(f"{t}\n" for t in tasks))
    spec = {"mapFile": map_path.name, "agentFile": "wh.agents", "taskFile": "wh.tasks", "teamSize": robots}
    (tmp / "wh.json").write_text(json.dumps(spec))
    model = tmp / "wh-model.npz"
    goals = [a for c in sorted(cells.tolist()) for a in ("--goal", f"r{c // width}c{c % width}")]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "QROUTE_MODEL": str(model)}
    began = time.perf_counter()
    subprocess.run([sys.executable, "-m", "qroute", "train", str(map_path), *goals, "-q"], env=env, check=True)
    train = time.perf_counter() - began
    with open_model(model) as m:
        prob = read_problem(tmp / "wh.json", m.layout)
        run = simulate(m, prob, "roundrobin", steps, 1.0, seed)
    conflicts = len(Rules(prob.layout).check(run.plan_array(), np.array(prob.starts), None))
    print(
        f"\nwarehouse {height} x {width}, {len(free):,} floor cells, {picks} task cells trained in {train:.1f} s: {robots:,} robots, "
        f"{steps:,} steps, {len(run.finished):,} tasks ({len(run.finished) / steps:.2f}/step); step median "
        f"{statistics.median(run.times) * 1000:.1f} ms, max {max(run.times) * 1000:.1f} ms (CPU max {max(run.cpu_times) * 1000:.1f} ms), "
        f"{run.late} late, setup "
        f"{run.setup_seconds:.1f} s, {conflicts} conflicts"
    )


def problem(tmp: Path, map_path: Path, robots: int, errands: int, seed: int) -> Path:
    import numpy as np

    rows = map_path.read_text().split("\n")[4:]
    cells = [r * 32 + c for r, row in enumerate(rows[:32]) for c, ch in enumerate(row) if ch in ".ES"]
    rng = np.random.default_rng(seed)
    starts = rng.choice(cells, robots, replace=False)
    tasks = rng.choice(cells, (10_000, errands))
    name = f"r{robots}-s{seed}"
    (tmp / f"{name}.agents").write_text(f"{robots}\n" + "".join(f"{s}\n" for s in starts))
    (tmp / f"{name}.tasks").write_text("10000\n" + "".join(",".join(map(str, t)) + "\n" for t in tasks))
    spec = {
        "mapFile": str(map_path),
        "agentFile": f"{name}.agents",
        "taskFile": f"{name}.tasks",
        "teamSize": robots,
        "numTasksReveal": 1,
        "taskAssignmentStrategy": "roundrobin",
    }
    path = tmp / f"{name}.json"
    path.write_text(json.dumps(spec))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", default=["100:500", "400:1000"], help="ROBOTS:STEPS pairs")
    parser.add_argument("--errands", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0, help="the instance's seed (starts, tasks)")
    parser.add_argument("--planner-seeds", type=int, nargs="+", help="the planner's seeds on the same instance (default: --seed)")
    parser.add_argument("--warehouse", action="store_true", help="also 1,000 robots x 1,000 steps on a 40,000-floor-cell warehouse")
    parser.add_argument("--rotation", action="store_true", help="the competition's heading model (target: 60%% of the best)")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from qroute.fleet.lifelong.files import read_problem
    from qroute.fleet.lifelong.simulate import simulate
    from qroute.fleet.rules import Rules
    from qroute.model.trained import open_model

    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        map_path = the_map(tmp)
        model = tmp / "model.npz"
        env = {**os.environ, "PYTHONPATH": str(ROOT), "QROUTE_MODEL": str(model)}
        began = time.perf_counter()
        subprocess.run([sys.executable, "-m", "qroute", "train", str(map_path), "--passable", "E", "-q"], env=env, check=True)
        train = time.perf_counter() - began
        print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
        print(f"map: {map_path.name}; trained every floor cell in {train:.1f} s\n")
        print(
            "| robots | steps | planner seed | tasks finished | tasks/step | best published | share | step median ms | step max ms "
            "| step max CPU ms | late | conflicts | turn errors |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for run_spec in args.runs:
            robots, steps = (int(v) for v in run_spec.split(":"))
            path = problem(tmp, map_path, robots, args.errands, args.seed)
            for planner_seed in args.planner_seeds or [args.seed]:
                with open_model(model) as m:
                    prob = read_problem(path, m.layout)
                    run = simulate(m, prob, "roundrobin", steps, 1.0, planner_seed, rotation=args.rotation)
                conflicts = len(Rules(prob.layout).check(run.plan_array(), np.array(prob.starts), None))
                turns = "-"
                if run.headings is not None:
                    from qroute.fleet.lifelong.rotation import check_layout, check_moves

                    turns = str(len(check_moves(run.plan_array(), np.stack(run.headings), check_layout(prob.layout))))
                best = BEST.get((robots, steps)) if args.errands == 1 else None
                share = f"{len(run.finished) / best:.1%}" if best else "-"
                shown_best = f"{best:,}" if best else "-"
                print(
                    f"| {robots:,} | {steps:,} | {planner_seed} | {len(run.finished):,} | {len(run.finished) / steps:.2f} | {shown_best} "
                    f"| {share} | {statistics.median(run.times) * 1000:.2f} | {max(run.times) * 1000:.1f} | {max(run.cpu_times) * 1000:.1f} "
                    f"| {run.late} | {conflicts} | {turns} |",
                    flush=True,
                )
        if args.warehouse:
            warehouse_run(tmp, 340, 260, 1000, 1000, 300, args.seed)


if __name__ == "__main__":
    main()
