"""A lifelong run written out: the competition's output JSON and qroute's positions JSON.

The competition's file (what its visualiser reads): ``actionModel``, ``AllValid``, ``teamSize``,
``start``, ``numTaskFinished``, ``sumOfCost`` (actions that are not waits: moves, and turns with ``--rotation``), ``makespan`` (the
steps run), ``actualPaths`` (one comma-separated action string per robot), ``plannerPaths`` (the
same: a late step's plan is not kept), ``plannerTimes`` (seconds per step), ``errors`` (conflicts:
none, every step is checked by construction), ``events`` (per robot ``[task, step, "assigned" |
"finished"]``), ``tasks`` (``[id, row, col, ...]``, one row and column per errand) and qroute's
``lateSteps``.

Actions. The competition's rotation model writes ``F`` (forward), ``R`` (turn clockwise), ``C``
(turn counter-clockwise) and ``W`` (wait). qroute's default model has no heading, so a move is written as
the compass direction taken, one letter per action: ``N`` (up, row - 1), ``S`` (down, row + 1),
``O`` (left, column - 1; "ouest", since ``W`` is the wait) and ``E`` (right, column + 1); ``W`` a
wait. ``actionModel`` is ``"qroute-4-connected"`` so no reader takes them for the rotation model's
letters. With ``--rotation`` the actions are the competition's own and ``actionModel`` is
``"MAPF_T"``. Off grids a move is written as the name of the location moved to.

Positions JSON: ``{"steps": T, "paths": [[location at t = 0 .. T], ...], "finished": [...]}``,
locations as row * width + col on grids and names on graph layouts; with ``--rotation`` also
``"headings"``, one list per robot (0 east, 1 south, 2 west, 3 north).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from qroute.fleet.lifelong.files import written
from qroute.fleet.lifelong.simulate import Run

MOVES = {(-1, 0): "N", (1, 0): "S", (0, -1): "O", (0, 1): "E"}


def actions(layout, path: np.ndarray) -> str:
    out = []
    grid = layout.grid
    for a, b in zip(path[:-1].tolist(), path[1:].tolist()):
        if a == b:
            out.append("W")
        elif grid is not None:
            (r0, c0), (r1, c1) = grid.location_cell[a], grid.location_cell[b]
            out.append(MOVES.get((int(r1 - r0), int(c1 - c0)), layout.names[b]))
        else:
            out.append(layout.names[b])
    return ",".join(out)


def _place(layout, location: int) -> list[Any]:
    if layout.grid is not None:
        r, c = layout.grid.location_cell[location]
        return [int(r), int(c)]
    return [layout.names[location]]


def competition_output(run: Run) -> dict:
    layout, problem = run.problem.layout, run.problem
    plan = run.plan_array()
    if run.headings is not None:
        from qroute.fleet.lifelong.rotation import actions as turns

        heads = np.stack(run.headings)
        paths = [turns(plan[:, k].tolist(), heads[:, k].tolist()) for k in range(plan.shape[1])]
    else:
        paths = [actions(layout, plan[:, k]) for k in range(plan.shape[1])]
    moves = sum(a != "W" for p in paths for a in p.split(",") if p)
    used = sorted({line for events in run.events for line, _, _ in events})
    return {
        "actionModel": "MAPF_T" if run.headings is not None else "qroute-4-connected",
        "AllValid": "Yes",
        "teamSize": plan.shape[1],
        "start": [[*_place(layout, int(s)), "E"] if layout.grid is not None else _place(layout, int(s)) for s in problem.starts],
        "numTaskFinished": len(run.finished),
        "sumOfCost": moves,
        "makespan": run.done,
        "actualPaths": paths,
        "plannerPaths": paths,
        "plannerTimes": [round(t, 6) for t in run.times],
        "errors": [],
        "events": [[[line, t, what] for line, t, what in events] for events in run.events],
        "tasks": [[line, *[v for e in problem.tasks[line] for v in _place(layout, e)]] for line in used],
        "lateSteps": run.late,
        "assignment": run.rule,
        "seed": run.seed,
    }


def positions_output(run: Run) -> dict:
    layout = run.problem.layout
    plan = run.plan_array()
    table = [written(layout, v) for v in range(layout.size)]
    out: dict[str, Any] = {
        "steps": run.done,
        "paths": [[table[v] for v in plan[:, k].tolist()] for k in range(plan.shape[1])],
        "finished": [{"robot": k, "task": line, "step": t} for k, line, t in run.finished],
        "assignment": run.rule,
        "lateSteps": run.late,
        "seed": run.seed,
    }
    if run.headings is not None:
        heads = np.stack(run.headings)
        out["headings"] = [heads[:, k].tolist() for k in range(heads.shape[1])]
    return out


@dataclass
class Picture:
    """What ``qroute.fleet.picture.draw_fleet`` reads, for the first steps of a lifelong run."""

    layout: Any
    plan: np.ndarray
    starts: np.ndarray
    goals: np.ndarray  # each robot's first errand (goals change as tasks arrive; the squares stay)


def picture_record(run: Run, steps: int) -> Picture:
    plan = run.plan_array()[: steps + 1]
    first = [events[0][0] if events else None for events in run.events]
    goals = np.array([run.problem.tasks[line][0] if line is not None else s for line, s in zip(first, run.problem.starts)], dtype=np.int64)
    return Picture(run.problem.layout, plan, plan[0], goals)
