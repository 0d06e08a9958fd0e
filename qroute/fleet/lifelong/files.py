"""The League of Robot Runners files, read into qroute locations, and qroute's own robots/tasks files.

Problem JSON: ``mapFile``, ``agentFile``, ``taskFile`` (paths relative to the JSON), ``teamSize``,
``numTasksReveal``, ``taskAssignmentStrategy``. The ``.map`` is MovingAI's format with ``@`` and
``T`` blocked and ``.``, ``E``, ``S`` free. ``.agents`` and ``.tasks``: a count on the first line,
then one line per robot (a cell, row * width + col) or per task (a cell; in 2024's files, errands
separated by commas, visited in order). On any qroute layout, ``--robots FILE --tasks FILE`` give
one start location name per line and one task per line (names, comma-separated errands).

Every refusal is one line naming the file and line (InputError).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qroute.errors import InputError, QrouteError, shown
from qroute.files.reading import read_text_file
from qroute.layouts.layout import Layout

COMPETITION_LEGEND = {"E": "floor", "S": "floor", "T": "blocked", "@": "blocked", ".": "floor"}
MAX_FILE_BYTES = 256 << 20


@dataclass
class Problem:
    layout: Layout
    starts: list[int]  # one location per robot
    tasks: list[tuple[int, ...]]  # each task's errands (locations), in order
    strategy: str | None = None  # the problem's taskAssignmentStrategy, when it names one
    reveal: int | None = None  # numTasksReveal (recorded; the rules here do not use it)
    source: str = ""


def read_text(path: Path, what: str) -> str:
    """The text of a competition file, through qroute's one capped reader (regular files only: a
    FIFO or a device is refused instead of blocking)."""
    return read_text_file(path, MAX_FILE_BYTES, InputError, what=what)


def map_rows(path: Path) -> list[str]:
    """The competition map's rows in qroute's characters (``.`` floor, ``#`` blocked)."""
    from qroute.layouts.movingai import parse_movingai

    return parse_movingai(read_text(path, "map file"), str(path), COMPETITION_LEGEND)


def same_map(layout: Layout, rows: list[str], path: Path) -> None:
    """Refuse a model whose layout is not this map (same size, same floor cells)."""
    grid = layout.grid
    blocked = np.array([[ch != "." for ch in row] for row in rows], dtype=bool)
    if grid is None or grid.shape != blocked.shape or not np.array_equal(grid.cell_location < 0, blocked):
        raise InputError(
            f"{path}: the model's layout {shown(layout.name)} is not this map; train the map first: qroute train {path} --passable E"
        )


def read_problem(path: Path, layout: Layout) -> Problem:
    """A competition problem JSON and the files it names, on ``layout`` (which must be its map)."""
    text = read_text(path, "problem file")
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}: not JSON: {exc.msg}") from None
    if not isinstance(spec, dict):
        raise InputError(f"{path}:1: a problem file is a JSON object with mapFile, agentFile and taskFile")
    for key in ("mapFile", "agentFile", "taskFile"):
        if not isinstance(spec.get(key), str):
            raise InputError(f"{path}: the problem names no {key} (a path relative to it)")
    base = path.parent
    same_map(layout, map_rows(base / spec["mapFile"]), base / spec["mapFile"])
    agents_path, tasks_path = base / spec["agentFile"], base / spec["taskFile"]
    starts = read_cells(read_text(agents_path, "agents file"), str(agents_path), layout, "robot start", errands=False)
    tasks = read_cells(read_text(tasks_path, "tasks file"), str(tasks_path), layout, "task", errands=True)
    team = spec.get("teamSize")
    if team is not None:
        if not isinstance(team, int) or isinstance(team, bool) or team < 1:
            raise InputError(f"{path}: teamSize must be a whole number of robots, 1 or more, got {shown(str(team))}")
        if team > len(starts):
            raise InputError(f"{path}: teamSize {team:,} asks for more robots than the {len(starts):,} starts of {agents_path}")
        starts = starts[:team]
    strategy = spec.get("taskAssignmentStrategy")
    reveal = spec.get("numTasksReveal")
    if not tasks:
        raise InputError(f"{tasks_path}: no tasks")
    problem = Problem(layout, [s[0] for s in starts], tasks, str(strategy) if strategy is not None else None, reveal, str(path))
    check_starts(problem, str(agents_path))
    return problem


def read_cells(text: str, source: str, layout: Layout, what: str, errands: bool) -> list[tuple[int, ...]]:
    """The lines after the count line, each one cell (or comma-separated cells, for tasks)."""
    grid = layout.grid
    assert grid is not None  # same_map has checked it is a grid
    height, width = grid.shape
    lines = text.splitlines()
    count = None
    out: list[tuple[int, ...]] = []
    for number, line in enumerate(lines, start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if count is None:
            try:
                count = int(line)
            except ValueError:
                raise InputError(f"{source}:{number}: expected the number of lines on the first line, got {shown(line)}") from None
            continue
        fields = [f.strip() for f in line.split(",")] if errands else [line]
        cells = []
        for field in fields:
            try:
                cell = int(field)
            except ValueError:
                raise InputError(f"{source}:{number}: expected a cell (row * {width} + col), got {shown(field)}") from None
            if not 0 <= cell < height * width:
                raise InputError(f"{source}:{number}: {what} cell {cell:,} is outside the {height} x {width} map")
            location = int(grid.cell_location[cell // width, cell % width])
            if location < 0:
                raise InputError(f"{source}:{number}: {what} cell {cell:,} (row {cell // width}, column {cell % width}) is an obstacle")
            cells.append(location)
        out.append(tuple(cells))
    if count is None:
        raise InputError(f"{source}:1: empty: expected the number of lines, then one line each")
    if count != len(out):
        raise InputError(f"{source}:1: the count says {count:,} lines, the file has {len(out):,}")
    return out


def read_named(text: str, source: str, layout: Layout, what: str, errands: bool) -> list[tuple[int, ...]]:
    """qroute's own files: one location name per line (tasks: comma-separated errands); # comments."""
    out: list[tuple[int, ...]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")] if errands else [line]
        cells = []
        for field in fields:
            try:
                cells.append(layout.index(field))
            except QrouteError as exc:
                raise InputError(f"{source}:{number}: {what}: {exc}") from None
        out.append(tuple(cells))
    if not out:
        raise InputError(f"{source}: no {what}s (one per line)")
    return out


def named_problem(robots_text: str, robots_source: str, tasks_text: str, tasks_source: str, layout: Layout) -> Problem:
    starts = read_named(robots_text, robots_source, layout, "robot start", errands=False)
    tasks = read_named(tasks_text, tasks_source, layout, "task", errands=True)
    problem = Problem(layout, [s[0] for s in starts], tasks, None, None, robots_source)
    check_starts(problem, robots_source)
    return problem


def check_starts(problem: Problem, source: str) -> None:
    seen: dict[int, int] = {}
    for i, start in enumerate(problem.starts):
        if start in seen:
            raise InputError(f"{source}: robots {seen[start] + 1} and {i + 1} start on one location: {problem.layout.names[start]}")
        seen[start] = i


def written(layout: Layout, location: int) -> int | str:
    """A location as the outputs write it: row * width + col on grids, else its name."""
    if layout.grid is not None:
        r, c = layout.grid.location_cell[location]
        return int(r) * layout.grid.shape[1] + int(c)
    return layout.names[location]
