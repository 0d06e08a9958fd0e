"""Pictures of large maps (issue 12): time, file size and memory of grid pictures up to 512 x 512
cells, and what importing the drawing code costs.

Side by side in one run: for maps of 64 x 64, 256 x 256 and 512 x 512 cells (generated
warehouses: shelving between one-cell aisles), the heat map with a route (``show-values`` /
``route --image``), the heat map with policy arrows (``show-policy --image``; the arrows are
left out above 64 x 64 cells), and visits of simulated trips, each as PNG and as SVG. Prints the
median of ``--runs`` drawings, the file size and the process's peak memory, and the import times
of ``qroute.output.pictures.draw`` (no matplotlib) and of matplotlib's Figure (what the first picture pays).

    python benchmarks/bench_pictures.py [--runs 3]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.warehouses import warehouse_grid  # noqa: E402
from qroute.layouts.layout import build_layout  # noqa: E402
from qroute.output.pictures import draw as pictures  # noqa: E402


def import_seconds(statement: str, runs: int) -> float:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", statement], check=True, cwd=ROOT)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def drawings(layout):
    """(name, keyword arguments) of the pictures drawn for one map, from made-up but typical data."""
    cells = layout.grid.location_cell.astype(np.int64)
    height, width = layout.grid.shape
    goal = int(np.argmin(np.abs(cells - [height - 2, width - 2]).sum(axis=1)))
    values = -np.abs(cells - cells[goal]).sum(axis=1).astype(np.float64)
    start = 0
    route = [start] + [int(i) for i in np.flatnonzero(cells[:, 0] == cells[start, 0])[1:20]] + [goal]
    next_hops = np.arange(1, layout.size + 1)
    next_hops[-1] = -1
    rng = np.random.default_rng(0)
    density = rng.poisson(3.0, layout.size) * (rng.random(layout.size) < 0.3)
    return [
        ("values + route", dict(values=values, route=route, goal=goal)),
        ("values + arrows", dict(values=values, next_hops=next_hops, goal=goal)),
        ("visits", dict(density=density, start=start, goal=goal)),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    floor = import_seconds("import numpy", 5)
    with_pictures = import_seconds("import qroute.output.pictures.draw, qroute.output.pictures.graphlayout, qroute.output.palette", 5)
    with_matplotlib = import_seconds("import numpy, matplotlib.figure, matplotlib.backends.backend_agg", 5)
    print(
        f"import numpy: {floor * 1000:.0f} ms; import qroute.output.pictures.draw, graphdraw, palette: {with_pictures * 1000:.0f} ms "
        f"(+{(with_pictures - floor) * 1000:.0f} ms); numpy + matplotlib's Figure and Agg: {with_matplotlib * 1000:.0f} ms "
        f"(+{(with_matplotlib - floor) * 1000:.0f} ms, paid by the first picture only)"
    )
    print()
    print("| map | floor cells | picture | block | image (pixels) | PNG time | PNG size | SVG time | SVG size |")
    print("| --- | ---: | --- | ---: | --- | ---: | ---: | ---: | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        for side in (64, 256, 512):
            layout = build_layout({"name": f"warehouse {side}", "grid": warehouse_grid(side, side)})
            for name, kwargs in drawings(layout):
                row = []
                for ext in ("png", "svg"):
                    path = Path(tmp) / f"map.{ext}"
                    times = []
                    for _ in range(args.runs):
                        started = time.perf_counter()
                        picture = pictures.grid_image(path, layout, **kwargs)
                        times.append(time.perf_counter() - started)
                    row += [f"{statistics.median(times):.2f} s", f"{path.stat().st_size / 1000:.0f} KB"]
                print(
                    f"| {side} x {side} | {layout.size:,} | {name} | {picture.block} | {picture.width} x {picture.height} | "
                    + " | ".join(row)
                    + " |"
                )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print()
    print(f"peak memory of this process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
