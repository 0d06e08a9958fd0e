"""A fleet instance: the robots (name, start, goal) on a layout, read and validated.

Robots come from a pairs file in the shapes ``route --pairs`` reads (``START GOAL`` lines; csv or
tsv with ``start``, ``goal`` and an optional ``robot`` column; JSON lines with an optional
``robot`` key), or from the first N lines of a MovingAI ``.scen`` file (x the column, y the row).

Refused, in one line naming the robot and its line (InputError, exit 2): an unknown or blocked
location, two robots starting (or ending) on one location, a goal its start cannot reach, N beyond
the scenario's lines. ``lower_bounds`` are each robot's exact shortest hop distance (the only
exact search the fleet planner does).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qroute.errors import InputError, QrouteError, shown
from qroute.layouts.layout import Layout

MAX_ROBOTS = 100_000


@dataclass(frozen=True)
class Robot:
    name: str
    start: int
    goal: int
    line: int | None = None  # where it stands in its input (1-based), for messages


@dataclass
class Instance:
    layout: Layout
    robots: list[Robot]
    source: str  # the robots' file (for messages)
    scenario: str | None = None  # the .scen file when the robots come from one
    warnings: list[str] = field(default_factory=list)
    distances: np.ndarray | None = None  # (R,) exact hop distance start -> goal, set by ``validate``
    goal_distances: tuple | None = None  # (distinct goals, (N, G) exact hops to each), set by ``validate``

    @property
    def starts(self) -> np.ndarray:
        return np.array([r.start for r in self.robots], dtype=np.int64)

    @property
    def goals(self) -> np.ndarray:
        return np.array([r.goal for r in self.robots], dtype=np.int64)

    def where(self, robot: Robot) -> str:
        return f"{self.source}:{robot.line}: robot {shown(robot.name)}" if robot.line else f"robot {shown(robot.name)}"

    @property
    def soc_lb(self) -> int:
        return int(self.distances.sum()) if self.distances is not None and len(self.distances) else 0

    @property
    def makespan_lb(self) -> int:
        return int(self.distances.max()) if self.distances is not None and len(self.distances) else 0


def default_name(index: int) -> str:
    return f"robot{index + 1}"


def robots_from_pairs(text: str, source: str, layout: Layout) -> Instance:
    """The robots of a pairs file (its text), named by its ``robot`` column/key or robot1, robot2, ..."""
    from qroute.routing.pairs import detect_pairs_format, read_pairs

    fmt = detect_pairs_format(text)
    pairs = read_pairs(text, source, fmt)
    names = _robot_names(text, source, fmt, len(pairs))
    robots = []
    for i, pair in enumerate(pairs):
        name = names[i] if names and names[i] else default_name(i)
        if pair.via:
            raise InputError(f"{source}:{pair.line}: robot {shown(name)}: a fleet robot has a start and a goal, no 'via' stops")
        robots.append(
            Robot(
                name,
                _location(layout, pair.start, source, pair.line, name, "start"),
                _location(layout, pair.goal, source, pair.line, name, "goal"),
                pair.line,
            )
        )
    if not robots:
        raise InputError(f"{source}: no robots (expected START GOAL lines, csv/tsv with start and goal columns, or JSON lines)")
    return Instance(layout, robots, source)


def _robot_names(text: str, source: str, fmt: str, count: int) -> list[str] | None:
    """The ``robot`` column of a csv/tsv, or the ``robot`` key of JSON lines; None when absent."""
    from qroute.routing.pairs import csv_records, split_lines

    if fmt in ("csv", "tsv"):
        records = [f for _, f in csv_records(text, "," if fmt == "csv" else "\t", source) if not f[0].lstrip().startswith("#")]
        header = [h.strip().lstrip("\ufeff").lower() for h in records[0]]
        if "robot" not in header:
            return None
        at = header.index("robot")
        return [f[at].strip() for f in records[1:]]
    if fmt == "json":
        names = []
        for line in split_lines(text):
            if line.strip() and not line.lstrip().startswith("#"):
                name = json.loads(line).get("robot")
                names.append(str(name) if name is not None else "")
        return names
    return None


def _location(layout: Layout, name: str, source: str, line: int, robot: str, what: str) -> int:
    try:
        return layout.index(name)
    except QrouteError as exc:
        raise InputError(f"{source}:{line}: robot {shown(robot)}: the {what}: {exc}") from None


def robots_from_scenario(path: str | Path, layout: Layout, agents: int | None) -> Instance:
    """The first ``agents`` lines (None: all) of a MovingAI MAPF scenario, as robots robot1 .. robotN."""
    from qroute.layouts.scenarios import read_scenario

    if layout.grid is None:
        raise InputError(f"{path}: scenario files are for grid maps, and layout {shown(layout.name)} lists its locations")
    scenario = read_scenario(path, layout)
    if agents is None:
        agents = len(scenario.problems)
    if agents > len(scenario.problems):
        raise InputError(f"{path}: --agents {agents:,} asks for more robots than the scenario's {len(scenario.problems):,} lines")
    problems = scenario.problems[:agents]
    robots = [Robot(default_name(i), p.start, p.goal, p.line) for i, p in enumerate(problems)]
    # MAPF scenarios give octile lengths in their last field; the fleet never uses them, so the
    # "not 8-connected" warning of route checks does not apply.
    warnings = [w for w in scenario.warnings if "8-connected" not in w]
    return Instance(layout, robots, str(path), scenario=str(path), warnings=warnings)


def validate(instance: Instance) -> Instance:
    """Refuse duplicate starts and goals and unreachable goals; set the exact lower bounds."""
    from qroute.mdp.exact import shortest_distances

    robots = instance.robots
    if len(robots) > MAX_ROBOTS:
        raise InputError(f"{instance.source}: {len(robots):,} robots, more than the {MAX_ROBOTS:,} qroute plans at once")
    names = instance.layout.names
    for what in ("start", "goal"):
        seen: dict[int, Robot] = {}
        for robot in robots:
            at = getattr(robot, what)
            other = seen.get(at)
            if other is not None:
                raise InputError(
                    f"{instance.where(robot)} has the same {what} as robot {shown(other.name)}"
                    f"{f' (line {other.line})' if other.line else ''}: {names[at]}"
                )
            seen[at] = robot
    named: dict[str, Robot] = {}
    for robot in robots:
        other = named.get(robot.name)
        if other is not None:
            raise InputError(f"{instance.where(robot)}: two robots have this name (the first on line {other.line})")
        named[robot.name] = robot
    goals, column = np.unique(instance.goals, return_inverse=True)
    dist = shortest_distances(instance.layout, goals, hops=True)  # (N, G) float32: the lower bounds only
    own = dist[instance.starts, column.reshape(-1)]
    for i in np.flatnonzero(~np.isfinite(own)).tolist()[:1]:
        robot = robots[i]
        raise InputError(f"{instance.where(robot)}: its goal {names[robot.goal]} cannot be reached from its start {names[robot.start]}")
    instance.distances = own.astype(np.int64)
    instance.goal_distances = (goals, dist)  # kept for the planner's pruning bounds
    return instance
