"""`qroute check` on an under-trained model against a converged one of the same layout (issue 18).

Trains layouts/large-warehouse.yaml (3,410 locations, every one a goal) twice into temporary model
files, converged (default options) and with ``--episodes 1`` (71% of its 11.6 million pairs go
round in loops), then times ``qroute check`` on both, interleaved round-robin so that load on the
machine falls on both alike. Prints the median wall and CPU (user + system) seconds of each and
their ratio; the target is an under-trained check within 2x the converged one.

    python benchmarks/bench_check.py [--runs 5] [--before CHECKOUT]

``--before CHECKOUT`` also times another checkout of qroute (``python -m qroute`` with that
checkout first on ``PYTHONPATH``) on the same two models, for a before/after comparison.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAYOUT = ROOT / "layouts" / "large-warehouse.yaml"


def timed(argv: list[str], env: dict, cwd: str) -> tuple[float, float]:
    """(wall, CPU) seconds of one run; check exits 1 on the under-trained model, which is its answer."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True, cwd=cwd)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode not in (0, 1) or "Traceback" in done.stderr:
        raise SystemExit(f"{' '.join(argv)} failed ({done.returncode}): {done.stderr.strip()}")
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--before", type=Path, help="another checkout of qroute to time side by side")
    args = parser.parse_args()
    checkouts = {"now": ROOT} | ({"before": args.before.resolve()} if args.before else {})
    # every run in the temporary folder: `python -m` puts the working folder first on sys.path
    with tempfile.TemporaryDirectory() as tmp:
        models = {"converged": Path(tmp) / "converged.npz", "--episodes 1": Path(tmp) / "one.npz"}
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        for name, model in models.items():
            extra = ["--episodes", "1"] if name == "--episodes 1" else []
            started = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "qroute", "train", str(LAYOUT), *extra, "--model", str(model), "--quiet"],
                env=env,
                check=True,
                stderr=subprocess.DEVNULL,
                cwd=tmp,
            )
            print(f"trained {name}: {time.perf_counter() - started:.1f} s", file=sys.stderr)
        figures: dict[tuple[str, str], list[tuple[float, float]]] = {}
        for _ in range(args.runs):
            for checkout, root in checkouts.items():
                run_env = {**os.environ, "PYTHONPATH": str(root)}
                for name, model in models.items():
                    argv = [sys.executable, "-m", "qroute", "check", "--model", str(model)]
                    figures.setdefault((checkout, name), []).append(timed(argv, run_env, tmp))
    load = os.getloadavg()[0]
    print(f"qroute check on large-warehouse, median of {args.runs} interleaved runs (load average {load:.1f} at the end)")
    print("| checkout | model | wall s | CPU s |")
    print("| --- | --- | --- | --- |")
    medians = {}
    for (checkout, name), runs in figures.items():
        wall, cpu = statistics.median(w for w, _ in runs), statistics.median(c for _, c in runs)
        medians[checkout, name] = wall, cpu
        print(f"| {checkout} | {name} | {wall:.2f} | {cpu:.2f} |")
    for checkout in checkouts:
        (wall1, cpu1), (wall0, cpu0) = medians[checkout, "--episodes 1"], medians[checkout, "converged"]
        print(f"{checkout}: under-trained / converged = {wall1 / wall0:.2f}x wall, {cpu1 / cpu0:.2f}x CPU (target <= 2x)")


if __name__ == "__main__":
    main()
