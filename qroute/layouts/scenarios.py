"""MovingAI scenario files (``.scen``): route problems with their optimal octile lengths.

The format (movingai.com/benchmarks/formats.html): an optional first line ``version 1`` (or
``version 1.0``), then one problem a line, tab- or space-separated::

    bucket  map  width  height  start_x  start_y  goal_x  goal_y  optimal_length

x is the column and y the row, 0-based from the top-left, as in qroute's ``r<y>c<x>`` names. The
optimal lengths assume 8-connected octile moves (straight 1, diagonal sqrt(2), no corner cutting).
``qroute.checking.scenarios`` routes every line with a model and compares the route's length with the line's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from qroute.errors import InputError, shown
from qroute.files.reading import MIB, read_text_file
from qroute.layouts.layout import Layout

MAX_SCENARIO_BYTES = 64 * MIB
FIELDS = "bucket map width height start_x start_y goal_x goal_y optimal_length"


@dataclass(frozen=True)
class Problem:
    line: int  # 1-based line number in the file
    bucket: int
    start: int  # locations of the layout
    goal: int
    optimal: float


@dataclass
class Scenario:
    path: str
    problems: list[Problem]
    warnings: list[str] = field(default_factory=list)

    @property
    def goals(self) -> list[int]:
        """The goals the problems name, each once, in the order they first appear."""
        return list(dict.fromkeys(p.goal for p in self.problems))


def read_scenario(path: str | Path, layout: Layout, buckets: list[int] | None = None) -> Scenario:
    """The problems of a scenario file for ``layout`` (a grid), those of ``buckets`` only if given.

    Refused (InputError, with file:line): a malformed line, a width or height that
    disagrees with the map, a start or goal outside the map or on a blocked cell. A line naming
    another map file than the layout's is a warning, as is a layout that is not 8-connected."""
    text = read_text_file(Path(path), MAX_SCENARIO_BYTES, InputError, what="scenario file")
    return parse_scenario(text, str(path), layout, buckets)


def parse_scenario(text: str, path: str, layout: Layout, buckets: list[int] | None = None) -> Scenario:
    grid = layout.grid
    if grid is None:
        raise InputError(f"{path}: scenario files are for grid maps, and layout {shown(layout.name)} lists its locations")
    height, width = grid.shape
    lines = text.split("\n")
    scenario = Scenario(path, [])
    other_maps: dict[str, int] = {}
    first = 0
    if lines and lines[0].split()[:1] == ["version"]:
        parts = lines[0].split()
        if len(parts) != 2 or parts[1] not in ("1", "1.0"):
            raise InputError(f"{path}:1: expected 'version 1' (or 'version 1.0'), got {shown(lines[0].strip())}")
        first = 1
    own_map = Path(layout.source).name
    for index in range(first, len(lines)):
        raw = lines[index].removesuffix("\r")
        if not raw.strip():
            continue
        number = index + 1
        parts = raw.split()
        if len(parts) != 9:
            raise InputError(f"{path}:{number}: a scenario line has 9 fields ({FIELDS}), this one has {len(parts)}: {shown(raw.strip())}")
        bucket, map_name = _whole(parts[0], "bucket", path, number), parts[1]
        w, h, sx, sy, gx, gy = (
            _whole(parts[i], name, path, number)
            for i, name in zip(range(2, 8), ("width", "height", "start_x", "start_y", "goal_x", "goal_y"))
        )
        try:
            optimal = float(parts[8])
        except ValueError:
            optimal = math.nan
        if not (math.isfinite(optimal) and optimal >= 0):
            raise InputError(f"{path}:{number}: optimal_length must be a number, 0 or more, got {shown(parts[8])}")
        if (w, h) != (width, height):
            raise InputError(
                f"{path}:{number}: the line says the map is {w} wide and {h} high, but {shown(layout.name)} is "
                f"{width} wide and {height} high"
            )
        start = _location(layout, sx, sy, "start", path, number)
        goal = _location(layout, gx, gy, "goal", path, number)
        if Path(map_name).name != own_map:
            other_maps.setdefault(map_name, number)
        if buckets is None or bucket in buckets:
            scenario.problems.append(Problem(number, bucket, start, goal, optimal))
    for map_name, number in other_maps.items():
        scenario.warnings.append(
            f"{path}:{number}: the scenario names the map {shown(map_name)}, not {shown(own_map)}, the file this model was trained on"
        )
    if layout.spec.get("moves") != 8 and has_diagonal(layout):  # without one, octile lengths are 4-connected lengths
        scenario.warnings.append(
            f"{path}: scenario lengths assume 8-connected octile moves, and {shown(layout.name)} has 4 moves "
            "per cell (train it with --moves 8)"
        )
    return scenario


def has_diagonal(layout: Layout) -> bool:
    """Whether the grid has a diagonal move 8-connected moves would allow: two floor cells at a
    corner whose two cells beside it are floor too (a 2 x 2 block of floor)."""
    assert layout.grid is not None  # scenario files are read against grids only
    floor = layout.grid.cell_location >= 0
    return bool((floor[:-1, :-1] & floor[1:, :-1] & floor[:-1, 1:] & floor[1:, 1:]).any())


def _whole(text: str, what: str, path: str, number: int) -> int:
    if not (text.isascii() and text.isdigit()) or len(text) > 18:
        raise InputError(f"{path}:{number}: {what} must be a whole number, 0 or more, got {shown(text)}")
    return int(text)


def _location(layout: Layout, x: int, y: int, what: str, path: str, number: int) -> int:
    assert layout.grid is not None  # the caller refused a layout without a grid
    reason = layout.grid.describe(y, x)
    if reason is not None:
        raise InputError(f"{path}:{number}: the {what} (x {x}, y {y}: cell r{y}c{x}) {reason}")
    return int(layout.grid.cell_location[y, x])
