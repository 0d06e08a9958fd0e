"""Layout reading and building, this checkout side by side with the code before the layout work.

    python benchmarks/bench_layout.py [--base COMMIT] [--repeat N]

The old code is taken from git (``--base``, default: where this branch left main) into a temporary
folder; each measurement runs in a fresh process for each version, one after the other, and
prints its median over ``--repeat`` runs. Measured:

- building a grid layout from its spec (what every model load does), 10^5 and 10^6 cells;
- loading the same grids from a YAML file (reading included);
- loading a 200,000-location chain written as a graph layout;
- the start-up cost a model load pays for the layout module (``import qroute.model.trained``), and
  whether it imports yaml;
- hostile inputs, new code only unless the old one survives them: a 9-level alias bomb
  (458 bytes), a 7000 x 7000 grid (peak memory of the refusal).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from warehouses import warehouse_grid  # noqa: E402

WORKER = textwrap.dedent("""
    import json, resource, sys, time
    kind, arg = sys.argv[1], sys.argv[2]
    started = time.perf_counter()
    out = {}
    if kind == "import":
        import qroute.model.trained
        out["yaml_imported"] = "yaml" in sys.modules
    elif kind == "build":
        from qroute.layouts.layout import build_layout
        spec = json.load(open(arg))
        started = time.perf_counter()
        layout = build_layout(spec)
        out["locations"], out["moves"] = layout.size, layout.move_count
    elif kind == "load":
        from qroute.layouts.layout import load_layout
        started = time.perf_counter()
        try:
            layout = load_layout(arg)
            out["locations"], out["moves"] = layout.size, layout.move_count
        except Exception as exc:  # the old code's crashes are part of the figures
            out["error"] = f"{type(exc).__name__}: {str(exc)[:120]}"
    out["seconds"] = time.perf_counter() - started
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))
""")


def run_worker(code_dir: Path, kind: str, arg: str, limit_gb: float | None = None, timeout: float = 600) -> dict:
    def limit() -> None:
        if limit_gb is not None:
            size = int(limit_gb * (1 << 30))
            resource.setrlimit(resource.RLIMIT_AS, (size, size))

    proc = subprocess.run(
        [sys.executable, "-c", WORKER, kind, arg],
        capture_output=True,
        text=True,
        preexec_fn=limit,
        cwd=str(code_dir),
        env=dict(os.environ, PYTHONPATH=str(code_dir)),
        timeout=timeout,
    )
    if proc.returncode != 0 or not proc.stdout.strip():
        return {"error": (proc.stderr.strip().splitlines() or ["exit code " + str(proc.returncode)])[-1][:160]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def median_of(code_dir: Path, kind: str, arg: str, repeat: int) -> dict:
    runs = [run_worker(code_dir, kind, arg) for _ in range(repeat)]
    if any("error" in r for r in runs):
        return next(r for r in runs if "error" in r)
    best = dict(runs[0])
    best["seconds"] = statistics.median(r["seconds"] for r in runs)
    best["peak_mb"] = statistics.median(r["peak_mb"] for r in runs)
    return best


def old_code(base: str, into: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", base, "qroute"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def write_inputs(folder: Path) -> dict[str, Path]:
    paths = {}
    for label, (height, width) in {"1e5": (224, 448), "1e6": (708, 1416)}.items():
        rows = warehouse_grid(height, width)
        spec = folder / f"grid-{label}.json"
        spec.write_text(json.dumps({"name": f"grid-{label}", "grid": rows}))
        yaml_path = folder / f"grid-{label}.yaml"
        yaml_path.write_text(f"name: grid-{label}\ngrid: |\n" + "".join(f"  {row}\n" for row in rows))
        paths[f"spec-{label}"], paths[f"yaml-{label}"] = spec, yaml_path
    n = 200_000
    chain = folder / "chain.yaml"
    chain.write_text(
        "locations: [" + ", ".join(f"L{i}" for i in range(n)) + "]\nadjacency:\n" + "".join(f"  L{i}: [L{i + 1}]\n" for i in range(n - 1))
    )
    paths["chain"] = chain
    bomb = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"] + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    paths["bomb"] = folder / "bomb.yaml"
    paths["bomb"].write_text("\n".join(bomb + ["locations: *a8"]) + "\n")
    giant = folder / "giant.yaml"
    with open(giant, "w") as f:
        f.write("grid: |\n")
        row = "  " + "." * 7000 + "\n"
        f.writelines(row for _ in range(7000))
    paths["giant"] = giant
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default=None, help="the commit of the old code [default: git merge-base HEAD main]")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    base = (
        args.base
        or subprocess.run(["git", "-C", str(ROOT), "merge-base", "HEAD", "main"], capture_output=True, text=True, check=True).stdout.strip()
    )
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        (tmp_path / "old").mkdir()
        old = old_code(base, tmp_path / "old")
        inputs = write_inputs(tmp_path)
        versions = {"before": old, "now": ROOT}
        print(f"layout benchmarks: before = {base[:10]}, now = this checkout; median of {args.repeat} fresh processes each")
        print(f"{'case':44} {'before':>22} {'now':>22} {'ratio':>8}")

        def row(case: str, before: dict, now: dict) -> None:
            def cell(r):
                return r["error"][:22] if "error" in r else f"{r['seconds']:.3f} s {r['peak_mb']:6.0f} MB"

            ratio = f"{before['seconds'] / now['seconds']:.1f}x" if "error" not in before and "error" not in now else ""
            print(f"{case:44} {cell(before):>22} {cell(now):>22} {ratio:>8}")

        for label in ("1e5", "1e6"):
            results = {v: median_of(d, "build", str(inputs[f"spec-{label}"]), args.repeat) for v, d in versions.items()}
            row(
                f"build_layout, grid spec of {label} cells ({results['now'].get('locations', 0):,} floor)",
                results["before"],
                results["now"],
            )
        for label in ("1e5", "1e6"):
            results = {v: median_of(d, "load", str(inputs[f"yaml-{label}"]), args.repeat) for v, d in versions.items()}
            row(f"load_layout, YAML grid of {label} cells", results["before"], results["now"])
        results = {v: median_of(d, "load", str(inputs["chain"]), max(1, args.repeat // 2)) for v, d in versions.items()}
        row("load_layout, 200,000-location chain (YAML)", results["before"], results["now"])
        results = {v: median_of(d, "import", "-", args.repeat) for v, d in versions.items()}
        row("import qroute.model.trained", results["before"], results["now"])
        print(
            f"  yaml imported by a model load: before {results['before'].get('yaml_imported')}, now {results['now'].get('yaml_imported')}"
        )
        print("hostile inputs (before: under a 2 GiB address-space limit and a 60 s timeout):")
        for case in ("bomb", "giant"):
            try:
                before = run_worker(old, "load", str(inputs[case]), limit_gb=2, timeout=60)
            except subprocess.TimeoutExpired:
                before = {"error": "over 60 s"}
            now = run_worker(ROOT, "load", str(inputs[case]))
            label = {"bomb": "9-level alias bomb (458 bytes)", "giant": "7000 x 7000 grid (49 MB of YAML)"}[case]
            row(label, before, now)
            print(f"  now: {now.get('error', 'loaded')[:100]} ({now['seconds']:.2f} s, peak {now['peak_mb']:.0f} MB)")


if __name__ == "__main__":
    main()
