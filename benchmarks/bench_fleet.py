"""qroute fleet on MovingAI-style MAPF instances: solved, soc/lb, makespan/lb, first-solution time,
soc/lb at the time limit, peak memory.

    python benchmarks/bench_fleet.py                  # every map, prints the markdown table
    python benchmarks/bench_fleet.py --quick          # 32x32 maps only, N = 50 and 100
    python benchmarks/bench_fleet.py --maps random-32-32-10 den312d

Maps: the MovingAI MAPF benchmark's random-32-32-10, random-32-32-20, warehouse-10-20-10-2-1 and
maze-128-128-10 from ../shared/maps/mapf when there (else generated of the same kind: random
obstacles, 10 x 2 shelving blocks with one-cell aisles, a maze with 10-wide corridors is replaced by
a 1-wide one), and den312d from ../shared/maps if present. Each instance: N seeded random distinct
starts and goals on floor cells reachable from each other, written as a ``.scen`` file; the model
is trained once per map on the goals of its largest N through ``qroute train MAP --scenarios FILE``
(value iteration on maps of more than 2,000 floor cells, where it is quicker than episodes). Each
instance is planned in its own process (so ru_maxrss is its own peak) with a 60 s limit for the
first plan and ``--improve`` seconds (default 10) of improvement after it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "maps"
SIZES = (50, 100, 200, 400)


def random_map(height: int, width: int, share: float, seed: int) -> list[str]:
    import numpy as np

    rng = np.random.default_rng(seed)
    blocked = rng.random((height, width)) < share
    return ["".join("@" if b else "." for b in row) for row in blocked]


def warehouse_map() -> list[str]:
    """161 x 63: 10 x 2 shelving blocks in rows of 10 (20 blocks across), one-cell aisles, open ends."""
    height, width = 63, 161
    rows = [["."] * width for _ in range(height)]
    for band in range(20):
        top = 2 + 3 * band
        if top + 2 > height - 1:
            break
        for block in range(10):
            left = 26 + 11 * block
            for r in (top, top + 1):
                for c in range(left, min(left + 10, width - 26)):
                    rows[r][c] = "@"
    return ["".join(r) for r in rows]


def write_map(path: Path, rows: list[str]) -> None:
    path.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")


def maps(tmp: Path, quick: bool) -> list[tuple[str, Path, tuple[int, ...]]]:
    mapf = SHARED / "mapf"
    out = []
    for name, make in (
        ("random-32-32-10", lambda: random_map(32, 32, 0.10, 1)),
        ("random-32-32-20", lambda: random_map(32, 32, 0.20, 2)),
        ("warehouse-10-20-10-2-1", warehouse_map),
    ):
        path = mapf / f"{name}.map"
        if not path.exists():
            path = tmp / f"{name}.map"
            write_map(path, make())
        out.append((name, path, (50, 100) if quick else SIZES))
    if quick:
        return out[:2]
    maze = mapf / "maze-128-128-10.map"
    if maze.exists():
        out.append(("maze-128-128-10", maze, SIZES))
    den = SHARED / "den312d.map"
    if den.exists():
        out.append(("den312d", den, (1000,)))
    return out


def write_scenario(map_path: Path, agents: int, seed: int, out: Path) -> None:
    """``agents`` lines of distinct random starts and goals on the largest connected floor region."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from qroute.layouts.layout import load_layout
    from qroute.mdp.exact import shortest_distances

    layout = load_layout(map_path)
    rng = np.random.default_rng(seed)
    # the region reachable from a random floor cell that reaches most of the map
    best = None
    for probe in rng.choice(layout.size, size=min(5, layout.size), replace=False).tolist():
        reach = np.flatnonzero(np.isfinite(shortest_distances(layout, np.array([probe]), hops=True)[:, 0]))
        if best is None or len(reach) > len(best):
            best = reach
    starts = rng.permutation(best)[:agents]
    goals = rng.permutation(best)[:agents]
    height, width = layout.grid.shape
    cells = layout.grid.location_cell
    lines = ["version 1"]
    for s, g in zip(starts.tolist(), goals.tolist()):
        (sy, sx), (gy, gx) = cells[s], cells[g]
        lines.append(f"0\t{map_path.name}\t{width}\t{height}\t{sx}\t{sy}\t{gx}\t{gy}\t0")
    out.write_text("\n".join(lines) + "\n")


def run_one(map_path: str, scenario: str, model_path: str, agents: int, limit: float, improve: float, seed: int) -> dict:
    """In this process: plan one instance, report the figures and this process's peak memory."""
    sys.path.insert(0, str(ROOT))
    from qroute.fleet.instance import robots_from_scenario, validate
    from qroute.fleet.planner import plan_fleet
    from qroute.fleet.rules import Rules, metrics
    from qroute.model.trained import open_model

    started, cpu_started = time.perf_counter(), time.process_time()
    model = open_model(model_path)
    instance = validate(robots_from_scenario(scenario, model.layout, agents))
    plan_started = time.perf_counter()
    first = {}

    def heard(result):
        if "soc" not in first:
            first["soc"] = metrics(result.plan, instance.goals).soc
            first["makespan"] = metrics(result.plan, instance.goals).makespan
            first["seconds"] = time.perf_counter() - started
            first["cpu"] = time.process_time() - cpu_started

    planned = plan_fleet(model, instance, limit, seed, on_plan=heard, improve_seconds=improve)
    out = {
        "agents": agents,
        "solved": planned.solved,
        "nodes": planned.search.nodes,
        "soc_lb": instance.soc_lb,
        "makespan_lb": instance.makespan_lb,
        "plan_seconds": time.perf_counter() - plan_started,
        "best_attempt": planned.search.best_attempt,
    }
    if planned.solved:
        final = planned.metrics
        out.update(
            first_soc=first["soc"],
            first_makespan=first["makespan"],
            first_seconds=first["seconds"],
            first_cpu=first["cpu"],
            soc=final.soc,
            makespan=final.makespan,
            optimal=planned.search.optimal,
            violations=len(Rules(model.layout).check(planned.plan, instance.starts, instance.goals)),
        )
    out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def train(map_path: Path, scenario: Path, model: Path) -> float:
    sys.path.insert(0, str(ROOT))
    from qroute.layouts.layout import load_layout

    method = ["--method", "value-iteration"] if load_layout(map_path).size > 2000 else []
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "qroute", "train", str(map_path), "--scenarios", str(scenario), "--model", str(model), "-q", *method],
        check=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--limit", type=float, default=60.0, help="seconds for the first plan")
    parser.add_argument("--improve", type=float, default=10.0, help="seconds of improvement after the first plan")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--maps", nargs="*", help="only these maps (names as in the table)")
    parser.add_argument("--run", nargs=4, metavar=("MAP", "SCEN", "MODEL", "N"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.run:
        m, s, model, n = args.run
        print(json.dumps(run_one(m, s, model, int(n), args.limit, args.improve, args.seed)))
        return
    rows = []
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, map_path, sizes in maps(tmp, args.quick):
            if args.maps and name not in args.maps:
                continue
            scen = tmp / f"{name}.scen"
            write_scenario(map_path, max(sizes), 1, scen)
            model = tmp / f"{name}.npz"
            trained = train(map_path, scen, model)
            print(f"{name}: trained {max(sizes)} goals in {trained:.1f} s", file=sys.stderr, flush=True)
            for n in sizes:
                done = subprocess.run(
                    [
                        sys.executable,
                        __file__,
                        "--run",
                        str(map_path),
                        str(scen),
                        str(model),
                        str(n),
                        "--limit",
                        str(args.limit),
                        "--improve",
                        str(args.improve),
                        "--seed",
                        str(args.seed),
                    ],
                    capture_output=True,
                    text=True,
                    cwd=ROOT,
                )
                if done.returncode != 0:
                    print(done.stderr, file=sys.stderr)
                    continue
                r = json.loads(done.stdout)
                r["map"] = name
                rows.append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
    print(table(rows, args, load))


def table(rows: list[dict], args, load) -> str:
    cpu = "?"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    lines = [
        f"Machine: {platform.machine()} {cpu}, {os.cpu_count()} cores (shared), load average at start "
        f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}; Python {platform.python_version()}. "
        f"Limit {args.limit:g} s for the first plan, then {args.improve:g} s of improvement; seed {args.seed}.",
        "",
        "| map | robots | solved | first plan (s) | its CPU (s) | soc/lb first | makespan/lb first | soc/lb at limit | makespan/lb at limit | nodes | peak memory (MiB) |",
        "| --- | ---: | :---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        if r["solved"]:
            lines.append(
                f"| {r['map']} | {r['agents']:,} | yes | {r['first_seconds']:.2f} | {r.get('first_cpu', float('nan')):.2f} | {r['first_soc'] / r['soc_lb']:.3f} | "
                f"{r['first_makespan'] / r['makespan_lb']:.3f} | {r['soc'] / r['soc_lb']:.3f} | {r['makespan'] / r['makespan_lb']:.3f} | "
                f"{r['nodes']:,} | {r['peak_mib']:.0f} |"
            )
        else:
            lines.append(
                f"| {r['map']} | {r['agents']:,} | no ({r['best_attempt']:,} at goals) | - | - | - | - | - | - | {r['nodes']:,} | {r['peak_mib']:.0f} |"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
