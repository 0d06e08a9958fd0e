"""Start-up time of everyday commands against the import floor (issue 10, section 3).

Side by side in one run, interleaved round-robin so that load on the machine falls on all alike:
``python -c "import numpy"`` (the floor), ``qroute route L9 L1`` on the guitar model,
``qroute --version`` and ``qroute --help``. Prints the median and the spread of each, and the
targets: route within the floor + 60 ms, --version and --help within 150 ms.

    python benchmarks/bench_startup.py [--runs 21] [--before CHECKOUT]

``--before CHECKOUT`` also times another checkout of qroute (``python -m qroute`` with that
checkout first on ``PYTHONPATH``), interleaved with this one run as ``python -m qroute`` the same
way, for a before/after comparison of a change.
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


def qroute_command() -> list[str]:
    """The installed ``qroute`` script beside this Python, as a user runs it."""
    script = Path(sys.executable).with_name("qroute")
    return [str(script)] if script.exists() else [sys.executable, "-m", "qroute"]


CPU: dict[str, list[float]] = {}  # CPU seconds (user + system) of each case's runs: steadier than wall time on a busy machine


def timed(argv: list[str], env: dict, name: str | None = None) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, check=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if name is not None:
        CPU.setdefault(name, []).append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=21)
    parser.add_argument("--before", type=Path, help="another checkout of qroute to time side by side")
    args = parser.parse_args()
    qroute = qroute_command() if args.before is None else [sys.executable, "-m", "qroute"]
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "QROUTE_MODEL": str(Path(tmp) / "guitar.npz")}
        if args.before is not None:
            env["PYTHONPATH"] = str(ROOT)
        subprocess.run([*qroute, "train", str(ROOT / "layouts" / "guitar.yaml"), "--quiet"], env=env, check=True)
        cases = {
            "python -c 'import numpy'": ([sys.executable, "-c", "import numpy"], env),
            "qroute route L9 L1": ([*qroute, "route", "L9", "L1"], env),
            "qroute --version": ([*qroute, "--version"], env),
            "qroute --help": ([*qroute, "--help"], env),
        }
        if args.before is not None:
            before_env = {**env, "QROUTE_MODEL": str(Path(tmp) / "before.npz"), "PYTHONPATH": str(args.before.resolve())}
            subprocess.run([*qroute, "train", str(ROOT / "layouts" / "guitar.yaml"), "--quiet"], env=before_env, check=True)
            for name in ("qroute route L9 L1", "qroute --version", "qroute --help"):
                cases[f"before: {name}"] = (cases[name][0], before_env)
        for argv, case_env in cases.values():  # warm the file cache
            timed(argv, case_env)
        times: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.runs):
            for name, (argv, case_env) in cases.items():
                times[name].append(timed(argv, case_env, name))
    median = {name: statistics.median(t) for name, t in times.items()}
    print(f"start-up, median of {args.runs} interleaved runs ({os.cpu_count()} cores, Python {sys.version.split()[0]}):")
    for name, t in times.items():
        cpu = statistics.median(CPU[name])
        print(f"  {name:<28} {1000 * median[name]:7.1f} ms   (min {1000 * min(t):.1f}, max {1000 * max(t):.1f}; CPU {1000 * cpu:.1f} ms)")
    floor = median["python -c 'import numpy'"]
    route = median["qroute route L9 L1"]
    print(f"route over the numpy floor: +{1000 * (route - floor):.1f} ms (target +60 ms): {'met' if route - floor <= 0.060 else 'NOT met'}")
    for name in ("qroute --version", "qroute --help"):
        print(f"{name}: {1000 * median[name]:.1f} ms (target 150 ms): {'met' if median[name] <= 0.150 else 'NOT met'}")


if __name__ == "__main__":
    main()
