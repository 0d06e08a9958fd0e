"""A lifelong plan re-scored: positions read back, the fleet rules checked, finished tasks recounted.

The recount replays the assignment rule over the plan alone (it does not trust the plan's own
``finished`` list): each robot's goal is its task's next errand, reached when the robot stands on
it after a step (t >= 1); after the last errand the task is finished at that step and the rule
gives the robot its next task. Conflicts and illegal moves are the fleet rules'
(qroute.fleet.rules): wrong start, a location off the floor, a jump, vertex and edge conflicts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from qroute.errors import InputError, shown
from qroute.fleet.lifelong.assign import Assigner
from qroute.fleet.lifelong.files import Problem
from qroute.fleet.rules import Rules, Violation


@dataclass
class Checked:
    steps: int
    finished: list[tuple[int, int, int]]  # (robot, task line, step)
    violations: list[Violation]
    claimed: int | None  # the plan's own count of finished tasks, when it gives one


def read_positions(text: str, source: str, layout) -> tuple[np.ndarray, np.ndarray | None, dict[tuple[int, int], str], int | None]:
    """(T + 1, R) locations (-1 off the floor), (T + 1, R) headings (None without), what the
    off-floor entries named, and the plan's claimed count of finished tasks."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{source}:{exc.lineno}: not JSON: {exc.msg}") from None
    if not isinstance(data, dict) or not isinstance(data.get("paths"), list) or not data["paths"]:
        raise InputError(f'{source}: a positions plan is a JSON object {{"steps": T, "paths": [[location, ...], ...]}}')
    paths = data["paths"]
    length = len(paths[0]) if isinstance(paths[0], list) else -1
    grid = layout.grid
    unknown: dict[tuple[int, int], str] = {}
    plan = np.full((max(length, 1), len(paths)), -1, dtype=np.int64)
    for k, path in enumerate(paths):
        if not isinstance(path, list) or len(path) != length or not path:
            raise InputError(f"{source}: robot {k}'s path is not a list of {max(length, 1):,} locations like the first robot's")
        for t, v in enumerate(path):
            at = -1
            if grid is not None and isinstance(v, int) and not isinstance(v, bool):
                height, width = grid.shape
                if 0 <= v < height * width:
                    at = int(grid.cell_location[v // width, v % width])
            elif isinstance(v, str):
                try:
                    at = layout.index(v)
                except Exception:
                    at = -1
            if at < 0:
                unknown[(t, k)] = str(v)
            plan[t, k] = at
    steps = data.get("steps")
    if steps is not None and steps != length - 1:
        raise InputError(f"{source}: 'steps' says {shown(str(steps))}, the paths have {length - 1:,} steps")
    claimed = data.get("finished")
    headings, turned = data.get("headings"), None
    if headings is not None:
        try:
            turned = np.array(headings, dtype=np.int64).T
        except (TypeError, ValueError):
            turned = None
        if turned is None or turned.shape != plan.shape:
            raise InputError(f"{source}: 'headings' must be one list of {length:,} headings (0 to 3) per robot, like 'paths'")
    return plan, turned, unknown, len(claimed) if isinstance(claimed, list) else None


def recount(plan: np.ndarray, problem: Problem, rule: str) -> list[tuple[int, int, int]]:
    """The tasks the plan finishes under ``rule``, replayed step by step."""
    n = plan.shape[1]
    assigner = Assigner(rule, n, len(problem.tasks))
    task: list[int | None] = [assigner.next(k) for k in range(n)]
    errand = [0] * n
    finished = []
    for t in range(1, len(plan)):
        row = plan[t].tolist()
        for k in range(n):
            line = task[k]
            if line is None or row[k] != problem.tasks[line][errand[k]]:
                continue
            if errand[k] + 1 < len(problem.tasks[line]):
                errand[k] += 1
                continue
            finished.append((k, line, t))
            task[k], errand[k] = assigner.next(k), 0
    return finished


def check_positions(text: str, source: str, problem: Problem, rule: str) -> tuple[Checked, dict[tuple[int, int], str]]:
    plan, headings, unknown, claimed = read_positions(text, source, problem.layout)
    if plan.shape[1] != len(problem.starts):
        raise InputError(f"{source}: the plan has {plan.shape[1]:,} robots, the problem {len(problem.starts):,}")
    violations = Rules(problem.layout).check(plan, np.array(problem.starts, dtype=np.int64), None)
    if headings is not None:  # the rotation model: every step F, R, C or W, facing east at t = 0
        from qroute.fleet.lifelong.rotation import check_layout, check_moves

        for k in np.flatnonzero(headings[0] != 0).tolist():
            violations.append(Violation("turn", k, 0, f"starts facing {int(headings[0, k])}, not east (0)"))
        violations += [Violation("turn", k, t, detail) for k, t, detail in check_moves(plan, headings, check_layout(problem.layout))]
        violations.sort(key=lambda v: v.t)
    return Checked(len(plan) - 1, recount(plan, problem, rule), violations, claimed), unknown
