"""The phases of ``qroute train``, before and after, side by side in one run.

    python benchmarks/bench_train.py                 # prints the figures (markdown)
    python benchmarks/bench_train.py --old-maze      # also the old code on the 512 x 512 maze (~5 min)
    python benchmarks/bench_train.py --old-rev REV   # the "before" code (default: BASELINE below)

Cases, each measured in fresh processes so that time and peak memory are their own:
- large-warehouse (shipped, 3,410 cells, all goals): planning (exact shortest routes), training and
  the after-training check in-process, and the whole ``qroute train`` process; the share of
  planning plus check in the whole training.
- generated ~600-cell warehouse, all goals: the whole ``qroute train`` process.
- a 512 x 512 depth-first-search maze with one-cell corridors (131,071 floor cells, seed 0, see
  mazes.py), 5 goals far apart: the whole ``qroute train`` process (time, peak RSS), episodes, and
  the share of shortest routes from ``qroute check``-style judging.
- a 200,000-location chain (one grid row) with one goal in its middle: planning (plan_training).
"Before" is the code at ``--old-rev``, checked out into a temporary git worktree; a case of the old
code that runs past ``--old-timeout`` seconds is stopped and reported as such.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from mazes import write_maze  # noqa: E402
from warehouses import write_layout  # noqa: E402

BASELINE = "f52cfb9"  # main before the scipy yardsticks and long-corridor learning


# ----------------------------------------------------------------------------------------------
# Workers: run in their own process with PYTHONPATH at the code under test; print one JSON line.


def work_phases(path: str, goals: list[str]) -> dict:
    from qroute.checking.optimality import check_model
    from qroute.layouts.layout import load_layout
    from qroute.learning.plan import TrainingOptions, plan_training
    from qroute.learning.training import train

    layout = load_layout(path)
    started = time.perf_counter()
    plan = plan_training(layout, TrainingOptions(goals=tuple(goals) or None))
    planned = time.perf_counter()
    model = train(plan)
    trained = time.perf_counter()
    report = check_model(model, hops=plan.hops)
    checked = time.perf_counter()
    return {
        "planning": planned - started,
        "training": trained - planned,
        "check": checked - trained,
        "episodes": model.training["episodes"],
        "optimal": report.optimal_fraction,
        "pairs": report.pairs,
    }


def work_plan(path: str, goals: list[str]) -> dict:
    from qroute.layouts.layout import load_layout
    from qroute.learning.plan import TrainingOptions, plan_training

    started = time.perf_counter()
    layout = load_layout(path)
    loaded = time.perf_counter()
    plan = plan_training(layout, TrainingOptions(goals=tuple(goals)))
    return {"load": loaded - started, "planning": time.perf_counter() - loaded, "longest": plan.longest_route}


def work_judge(path: str, model_path: str) -> dict:
    from qroute.checking.optimality import check_model
    from qroute.model.trained import load_model

    report = check_model(load_model(model_path))
    return {"optimal": report.optimal_fraction, "pairs": report.pairs, "episodes": load_model(model_path).training["episodes"]}


WORKERS = {"phases": work_phases, "plan": work_plan, "judge": work_judge}


# ----------------------------------------------------------------------------------------------
# Running a process and measuring it


def measured(args: list[str], tree: Path, timeout: float | None = None) -> dict:
    """Run ``args`` with the qroute of ``tree``: wall seconds, peak RSS (MB), exit code, stdout."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = tempfile.TemporaryFile()
    started = time.perf_counter()
    proc = subprocess.Popen(args, cwd=tree, env=env, stdout=out, stderr=subprocess.DEVNULL)
    deadline = None if timeout is None else started + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if deadline is not None and time.perf_counter() > deadline:
            proc.kill()
            os.wait4(proc.pid, 0)
            return {"seconds": time.perf_counter() - started, "timeout": True}
        time.sleep(0.02)
    seconds = time.perf_counter() - started
    out.seek(0)
    return {
        "seconds": seconds,
        "rss_mb": usage.ru_maxrss / 1024,
        "code": os.waitstatus_to_exitcode(status),
        "stdout": out.read().decode(),
        "timeout": False,
    }


def worker(kind: str, tree: Path, *args: str, timeout: float | None = None) -> dict:
    result = measured([sys.executable, str(HERE / "bench_train.py"), "--worker", kind, *args], tree, timeout)
    if result["timeout"]:
        return result
    if result["code"] != 0:
        raise SystemExit(f"worker {kind} {args} failed in {tree}")
    return {**json.loads(result["stdout"].strip().splitlines()[-1]), "seconds": result["seconds"], "rss_mb": result["rss_mb"]}


def train_process(tree: Path, layout: Path, goals: list[str], model: Path, timeout: float | None = None) -> dict:
    args = [sys.executable, "-m", "qroute", "train", str(layout), "--model", str(model)]
    for goal in goals:
        args += ["--goal", goal]
    result = measured(args, tree, timeout)
    if not result["timeout"] and result["code"] != 0:
        raise SystemExit(f"qroute train {layout} failed in {tree}")
    return result


def old_tree(rev: str, where: Path) -> Path:
    subprocess.run(["git", "worktree", "add", "--detach", "--quiet", str(where), rev], cwd=ROOT, check=True)
    return where


# ----------------------------------------------------------------------------------------------


def seconds(x: dict, key: str = "seconds") -> str:
    return f"> {x['seconds']:.0f} s (stopped)" if x.get("timeout") else f"{x[key]:.2f} s"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--old-rev", default=BASELINE)
    parser.add_argument("--old-timeout", type=float, default=120.0)
    parser.add_argument("--old-maze", action="store_true", help="also train the maze with the old code")
    args = parser.parse_args()
    if args.worker:
        kind, path, *rest = args.worker
        print(json.dumps(WORKERS[kind](path, *([rest] if kind != "judge" else rest))))
        return

    new = ROOT
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        old = old_tree(args.old_rev, tmp / "old")
        try:
            report(args, new, old, tmp)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, check=False)


def report(args, new: Path, old: Path, tmp: Path) -> None:
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{platform.system()} {platform.machine()}. Run: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"`python benchmarks/bench_train.py`, before = `{args.old_rev}`.",
        "",
    ]

    # large-warehouse: phases in-process, and the whole command
    large = ROOT / "layouts" / "large-warehouse.yaml"
    lines += [
        "| large-warehouse, all 3,410 goals | planning | training | check | planning + check | whole `qroute train` | episodes | peak RSS |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, tree in (("before", old), ("after", new)):
        phases = worker("phases", tree, str(large))
        whole = train_process(tree, large, [], tmp / f"large-{name}.npz")
        share = (phases["planning"] + phases["check"]) / whole["seconds"]
        lines.append(
            f"| {name} | {phases['planning']:.2f} s | {phases['training']:.2f} s | {phases['check']:.2f} s | "
            f"{phases['planning'] + phases['check']:.2f} s ({share:.0%} of the whole) | {whole['seconds']:.2f} s | "
            f"{phases['episodes']} | {whole['rss_mb']:.0f} MB |"
        )
        assert phases["optimal"] == 1.0
    lines.append("")

    # the ~600-cell generated warehouse, all goals
    small = tmp / "warehouse-600.yaml"
    cells = write_layout(small, 600)
    runs = {
        name: [train_process(tree, small, [], tmp / f"w600-{name}.npz") for _ in range(3)]
        for name, tree in (("before", old), ("after", new))
    }
    lines += [
        f"Generated warehouse, {cells} cells, all goals, whole `qroute train` process (median of 3): "
        + ", ".join(f"{name} {sorted(r['seconds'] for r in rs)[1]:.2f} s" for name, rs in runs.items())
        + ".",
        "",
    ]

    # the 512 x 512 maze
    maze = tmp / "maze-512.yaml"
    cells, goals = write_maze(maze, 256, goals=5, seed=0)
    lines += [
        f"| 512 x 512 maze, {cells:,} floor cells, 5 goals far apart | whole `qroute train` | episodes | peak RSS | shortest routes |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for name, tree in (("before", old), ("after", new)):
        if name == "before" and not args.old_maze:
            lines.append("| before | (not run; --old-maze) | | | |")
            continue
        model = tmp / f"maze-{name}.npz"
        whole = train_process(tree, maze, goals, model, timeout=None if name == "after" else 3600)
        judged = worker("judge", new, str(maze), str(model))
        lines.append(
            f"| {name} | {seconds(whole)} | {judged['episodes']:,} | {whole['rss_mb']:.0f} MB | "
            f"{judged['optimal']:.1%} of {judged['pairs']:,} pairs |"
        )
    lines.append("")

    # planning a 200,000-location chain with one goal
    chain = tmp / "chain.yaml"
    chain.write_text("name: chain-200000\ngrid: |\n  " + "." * 200_000 + "\n")
    lines += ["| 200,000-location chain, one goal (r0c100000) | loading | planning |", "| --- | ---: | ---: |"]
    for name, tree in (("before", old), ("after", new)):
        planned = worker("plan", tree, str(chain), "r0c100000", timeout=args.old_timeout if name == "before" else None)
        if planned.get("timeout"):
            lines.append(f"| {name} | | {seconds(planned)} |")
        else:
            lines.append(f"| {name} | {planned['load']:.2f} s | {planned['planning']:.2f} s |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
