"""Fleet plans written and read: text, json, csv (``robot,t,location``) and the LaCAM/PIBT result file.

The result file is the one LaCAM, LaCAM*, PIBT and their visualiser (mapf-visualizer) read and
write: ``key=value`` header lines (``agents``, ``map_file``, ``solver``, ``solved``, ``soc``,
``soc_lb``, ``makespan``, ``makespan_lb``, ``sum_of_loss``, ``sum_of_loss_lb``, ``comp_time`` in
ms, ``seed``, ``starts``, ``goals``), then ``solution=`` and one line per time step,
``t:(x,y),(x,y),...,`` with x the column and y the row. Grids only.

Reading accepts any of the four written shapes but text (json, csv, result), from qroute or from
another solver; a step naming no floor location is kept as -1, for the checker to report.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from qroute.errors import InputError, OptionError, QrouteError, shown
from qroute.output.formats import TableWriter, write_json

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout

FORMATS = ("text", "json", "csv", "result")


@dataclass
class PlanRecord:
    """What every writer needs: robots, the plan, metrics and bounds, how it was found."""

    layout: Layout
    names: list[str]
    starts: np.ndarray
    goals: np.ndarray
    plan: np.ndarray  # (T + 1, R)
    arrivals: list[int | None]
    soc: int
    makespan: int
    sum_of_loss: int
    soc_lb: int
    makespan_lb: int
    solved: bool
    optimal: bool = False
    seconds: float = 0.0
    first_seconds: float | None = None
    nodes: int = 0
    seed: int = 0
    solver: str = "qroute-lacam*"
    interrupted: bool = False


def write_plan(out: IO[str], record: PlanRecord, fmt: str, arrow: str = " → ") -> None:
    if fmt == "json":
        write_json(out, json_record(record))
    elif fmt == "csv":
        writer = TableWriter(out, "csv", ("robot", "t", "location"))
        names = record.layout.names
        for i, name in enumerate(record.names):
            for t, v in enumerate(_own_path(record, i)):
                writer.row((name, t, names[v]))
    elif fmt == "result":
        out.write(result_text(record))
    else:
        out.write(text_plan(record, arrow))


def _own_path(record: PlanRecord, i: int) -> list[int]:
    """Robot i's steps up to its arrival (the whole plan when it never arrives)."""
    arrival = record.arrivals[i]
    end = len(record.plan) if arrival is None else arrival + 1
    return record.plan[:end, i].tolist()


def text_plan(record: PlanRecord, arrow: str = " → ") -> str:
    names = record.layout.names
    width = max((len(n) for n in record.names), default=0)
    lines = []
    for i, name in enumerate(record.names):
        path = _own_path(record, i)
        stops = [names[path[0]]] + [names[v] + (" (wait)" if v == u else "") for u, v in zip(path, path[1:])]
        arrival = record.arrivals[i]
        end = f"arrives at t={arrival}" if arrival is not None else "does not reach its goal"
        lines.append(f"{name.ljust(width)}  {arrow.join(stops)}   ({end})")
    return "\n".join(lines) + ("\n" if lines else "")


def json_record(record: PlanRecord) -> dict:
    names = record.layout.names
    robots = [
        {
            "name": n,
            "start": names[int(record.starts[i])],
            "goal": names[int(record.goals[i])],
            "path": [names[v] for v in _own_path(record, i)],
            "arrival": record.arrivals[i],
        }
        for i, n in enumerate(record.names)
    ]
    return {
        "solver": record.solver,
        "layout": record.layout.name,
        "solved": record.solved,
        "optimal": record.optimal,
        "interrupted": record.interrupted,
        "robots": robots,
        "soc": record.soc,
        "soc_lb": record.soc_lb,
        "makespan": record.makespan,
        "makespan_lb": record.makespan_lb,
        "sum_of_loss": record.sum_of_loss,
        "sum_of_loss_lb": record.soc_lb,
        "first_solution_seconds": record.first_seconds,
        "seconds": record.seconds,
        "nodes": record.nodes,
        "seed": record.seed,
    }


def check_result_layout(layout) -> None:
    if layout.grid is None:
        raise OptionError(f"--format result writes grid cells (x, y); layout {shown(layout.name)} lists its locations: use json or csv")


def result_text(record: PlanRecord) -> str:
    layout = record.layout
    check_result_layout(layout)
    assert layout.grid is not None  # check_result_layout refused a layout without a grid
    cells = layout.grid.location_cell
    xy = [f"({c},{r})," for r, c in cells.tolist()]
    header = [
        f"agents={len(record.names)}",
        f"map_file={Path(layout.source).name if layout.source else layout.name}",
        f"solver={record.solver}",
        f"solved={int(record.solved)}",
        f"soc={record.soc}",
        f"soc_lb={record.soc_lb}",
        f"makespan={record.makespan}",
        f"makespan_lb={record.makespan_lb}",
        f"sum_of_loss={record.sum_of_loss}",
        f"sum_of_loss_lb={record.soc_lb}",
        f"comp_time={round(record.seconds * 1000)}",
        f"seed={record.seed}",
        "starts=" + "".join(xy[v] for v in record.starts.tolist()),
        "goals=" + "".join(xy[v] for v in record.goals.tolist()),
        "solution=",
    ]
    body = [f"{t}:" + "".join(xy[v] for v in row) for t, row in enumerate(record.plan.tolist())]
    return "\n".join(header + body) + "\n"


# ----------------------------------------------------------------------------------------------
# Reading


@dataclass
class ReadPlan:
    fmt: str
    names: list[str]
    paths: list[list[int]]  # -1 where a step names no floor location
    starts: np.ndarray | None = None  # what the file says (json, result), else None
    goals: np.ndarray | None = None
    unknown: dict = field(default_factory=dict)  # (t, robot) -> the text that named no floor location
    header: dict = field(default_factory=dict)  # a result file's key=value lines


def detect_plan_format(text: str) -> str:
    for line in text.split("\n"):
        line = line.strip().lstrip("\ufeff")
        if not line:
            continue
        if line.startswith("{"):
            return "json"
        if re.match(r"^[a-z_]+=", line):
            return "result"
        return "csv"
    return "csv"


def read_plan(text: str, source: str, layout) -> ReadPlan:
    fmt = detect_plan_format(text)
    if fmt == "json":
        return _read_json(text, source, layout)
    if fmt == "result":
        return _read_result(text, source, layout)
    return _read_csv(text, source, layout)


def _location(layout, name: str, plan: ReadPlan, t: int, i: int) -> int:
    try:
        return layout.index(name)
    except QrouteError:  # unknown or blocked: the checker reports it
        plan.unknown[(t, i)] = name
        return -1


def _read_json(text: str, source: str, layout) -> ReadPlan:
    try:
        obj = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError(
            f"{source}: not a JSON plan: {exc.msg} at line {exc.lineno}"
            if isinstance(exc, json.JSONDecodeError)
            else f"{source}: not a JSON plan"
        ) from None
    robots = obj.get("robots") if isinstance(obj, dict) else None
    if not isinstance(robots, list) or not robots:
        raise InputError(f"{source}: a JSON plan is an object with a non-empty 'robots' list")
    plan = ReadPlan("json", [], [])
    starts, goals = [], []
    for i, robot in enumerate(robots):
        path = robot.get("path") if isinstance(robot, dict) else None
        if not isinstance(path, list) or not path or not all(isinstance(p, str) for p in path):
            raise InputError(f"{source}: robot #{i + 1}: 'path' must be a non-empty list of location names")
        plan.names.append(str(robot.get("name", f"robot{i + 1}")))
        plan.paths.append([_location(layout, p, plan, t, i) for t, p in enumerate(path)])
        starts.append(robot.get("start"))
        goals.append(robot.get("goal"))
    if all(isinstance(s, str) for s in starts):
        plan.starts = np.array([_named(layout, s, source, "start") for s in starts])
    if all(isinstance(g, str) for g in goals):
        plan.goals = np.array([_named(layout, g, source, "goal") for g in goals])
    return plan


def _named(layout, name: str, source: str, what: str) -> int:
    try:
        return layout.index(name)
    except QrouteError as exc:
        raise InputError(f"{source}: a robot's {what}: {exc}") from None


def _read_csv(text: str, source: str, layout) -> ReadPlan:
    from qroute.routing.pairs import csv_records

    records = csv_records(text, ",", source)
    first = next(records, None)
    if first is None:
        raise InputError(f"{source}: an empty plan")
    number, header = first
    columns = [h.strip().lstrip("\ufeff").lower() for h in header]
    if columns != ["robot", "t", "location"]:
        raise InputError(f"{source}:{number}: a csv plan has the header robot,t,location, got {shown(','.join(header))}")
    plan = ReadPlan("csv", [], [])
    index: dict[str, int] = {}
    for number, fields in records:
        if len(fields) != 3:
            raise InputError(f"{source}:{number}: expected 3 fields (robot,t,location), got {len(fields)}")
        name, t_text, where = fields[0], fields[1].strip(), fields[2]
        if not (t_text.isascii() and t_text.isdigit()):
            raise InputError(f"{source}:{number}: t must be a whole number, got {shown(t_text)}")
        i = index.setdefault(name, len(plan.names))
        if i == len(plan.names):
            plan.names.append(name)
            plan.paths.append([])
        if int(t_text) != len(plan.paths[i]):
            raise InputError(
                f"{source}:{number}: robot {shown(name)}: expected t={len(plan.paths[i])} (its steps in order from 0), got {t_text}"
            )
        plan.paths[i].append(_location(layout, where, plan, int(t_text), i))
    if not plan.names:
        raise InputError(f"{source}: the plan has no rows")
    return plan


_CELL = re.compile(r"\((-?\d+),(-?\d+)\)")


def _cells(text: str, layout, plan: ReadPlan | None, t: int) -> list[int]:
    grid = layout.grid
    height, width = grid.shape
    out = []
    for i, (x, y) in enumerate(_CELL.findall(text)):
        x, y = int(x), int(y)
        v = int(grid.cell_location[y, x]) if 0 <= x < width and 0 <= y < height else -1
        if v < 0 and plan is not None:
            plan.unknown[(t, i)] = f"({x},{y})"
        out.append(v)
    return out


def _read_result(text: str, source: str, layout) -> ReadPlan:
    if layout.grid is None:
        raise InputError(f"{source}: a result file gives grid cells (x, y); layout {shown(layout.name)} lists its locations")
    plan = ReadPlan("result", [], [])
    lines = text.split("\n")
    at = 0
    while at < len(lines) and lines[at].strip() != "solution=":
        line = lines[at].strip()
        at += 1
        if not line:
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise InputError(f"{source}:{at}: expected key=value before 'solution=', got {shown(line)}")
        plan.header[key.strip()] = value.strip()
    if at >= len(lines):
        raise InputError(f"{source}: no 'solution=' line: not a result file")
    steps: list[list[int]] = []
    for number in range(at + 2, len(lines) + 1):
        line = lines[number - 1].strip()
        if not line:
            continue
        m = re.match(r"^(\d+):(.*)$", line)
        if not m or int(m.group(1)) != len(steps):
            raise InputError(f"{source}:{number}: expected '{len(steps)}:(x,y),(x,y),...', got {shown(line)}")
        steps.append(_cells(m.group(2), layout, plan, len(steps)))
    if not steps:
        raise InputError(f"{source}: the solution has no time steps")
    agents = len(steps[0])
    declared = plan.header.get("agents")
    if declared is not None and declared.isdigit() and int(declared) != agents:
        raise InputError(f"{source}: agents={declared}, but the solution's step 0 places {agents}")
    for t, row in enumerate(steps):
        if len(row) != agents:
            raise InputError(f"{source}: step {t} places {len(row)} robots, step 0 places {agents}")
    plan.names = [f"robot{i + 1}" for i in range(agents)]
    plan.paths = [[row[i] for row in steps] for i in range(agents)]
    for key, attr in (("starts", "starts"), ("goals", "goals")):
        if key in plan.header:
            cells = _cells(plan.header[key], layout, None, 0)
            if len(cells) == agents and min(cells, default=0) >= 0:
                setattr(plan, attr, np.array(cells))
    return plan
