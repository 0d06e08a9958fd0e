"""The rules of a fleet plan, its metrics, and the checker that names every violation.

A plan gives every robot one location per time step 0, 1, ..., T (a robot whose list ends early
stays where its list ends). The rules:

- at t = 0 each robot is at its start;
- each step is one allowed move of the layout (moves are directed: one-way moves are respected)
  or a wait, whatever the move's distance;
- no two robots on one location at one time step (vertex conflict);
- no two robots swap locations along one step (edge conflict);
- every robot ends at its goal; on the way it may pass its goal, or leave it to let another pass.

Metrics: a robot's arrival is the first time step after which it stays at its goal; the sum of
costs (soc) sums the arrivals, the makespan is the largest; the sum of loss counts, per robot, the
steps that are not a wait at its goal (LaCAM's objective; never more than the soc).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("wrong start", "blocked", "jump", "vertex", "edge", "goal not reached")


@dataclass(frozen=True)
class Violation:
    kind: str
    robot: int  # index of the robot
    t: int  # the time step (for a move, the step it arrives at)
    detail: str
    other: int | None = None  # the other robot of a vertex or edge conflict


@dataclass(frozen=True)
class Metrics:
    robots: int
    arrived: int  # robots that end at their goal
    soc: int
    makespan: int
    sum_of_loss: int
    arrivals: list[int | None]


def padded(paths: list[list[int]]) -> np.ndarray:
    """(T + 1, R) locations, each path held at its last location until the longest ends."""
    steps = max((len(p) for p in paths), default=1)
    out = np.empty((steps, len(paths)), dtype=np.int64)
    for i, p in enumerate(paths):
        out[: len(p), i] = p
        out[len(p) :, i] = p[-1] if p else -1
    return out


def metrics(plan: np.ndarray, goals: np.ndarray | None) -> Metrics:
    """Arrivals, soc, makespan and sum of loss of a (T + 1, R) plan; with no goals, each robot's
    last location is taken as its goal."""
    plan = np.asarray(plan)
    goals = plan[-1] if goals is None else np.asarray(goals)
    at_goal = plan == goals[None, :]
    away = ~at_goal
    steps = len(plan)
    # arrival: 1 + the last step away from the goal (0 if never away); None if not there at the end
    last_away = np.where(away.any(axis=0), steps - 1 - np.argmax(away[::-1], axis=0), -1)
    ends = at_goal[-1]
    arrivals = [int(a) + 1 if e else None for a, e in zip(last_away.tolist(), ends.tolist())]
    done = [a for a in arrivals if a is not None]
    staying = at_goal[1:] & at_goal[:-1]
    loss = int((~staying).sum()) if steps > 1 else 0
    # a robot that has arrived for good pays no more steps (waits at its goal are free)
    return Metrics(plan.shape[1], int(ends.sum()), int(sum(done)), int(max(done, default=0)), loss, arrivals)


class Rules:
    """The moves of a layout, for checking plans against it (and, with issue 20, step by step)."""

    def __init__(self, layout):
        self.layout = layout
        n = layout.size
        self.n = n
        keys = layout.sources.astype(np.int64) * n + layout.targets.astype(np.int64)
        self.moves = np.unique(keys)

    def allowed(self, frm: np.ndarray, to: np.ndarray) -> np.ndarray:
        """Which steps frm -> to are a wait or an allowed move (both valid locations)."""
        frm, to = np.asarray(frm, dtype=np.int64), np.asarray(to, dtype=np.int64)
        keys = frm * self.n + to
        at = np.searchsorted(self.moves, keys)
        found = (at < len(self.moves)) & (self.moves[np.minimum(at, len(self.moves) - 1)] == keys)
        return (frm == to) | found

    def check(self, plan: np.ndarray, starts: np.ndarray | None, goals: np.ndarray | None, limit: int | None = None) -> list[Violation]:
        """Every violation of a (T + 1, R) plan (locations, -1 where a step names no floor
        location), in time order; ``starts``/``goals`` None: not checked. ``limit``: stop after so many."""
        plan = np.asarray(plan, dtype=np.int64)
        out: list[Violation] = []
        names = self.layout.names

        def name(v: int) -> str:
            return names[v] if v >= 0 else "?"

        def full() -> bool:
            return limit is not None and len(out) >= limit

        if starts is not None:
            for i in np.flatnonzero(plan[0] != starts).tolist():
                out.append(Violation("wrong start", i, 0, f"starts at {name(plan[0, i])}, not at its start {names[starts[i]]}"))
        blocked = np.argwhere(plan < 0)
        for t, i in blocked.tolist():
            out.append(Violation("blocked", i, t, "is on no floor location (blocked, outside the map or unknown)"))
        if full():
            return out[:limit]
        for t in range(1, len(plan)):
            a, b = plan[t - 1], plan[t]
            valid = (a >= 0) & (b >= 0)
            bad = valid & ~self.allowed(np.maximum(a, 0), np.maximum(b, 0))
            for i in np.flatnonzero(bad).tolist():
                out.append(Violation("jump", i, t, f"moves {names[a[i]]} -> {names[b[i]]}, which is not an allowed move"))
            # vertex conflicts: robots sharing a location at t
            order = np.argsort(b, kind="stable")
            sb = b[order]
            same = np.flatnonzero((sb[1:] == sb[:-1]) & (sb[1:] >= 0))
            seen: dict[int, int] = {}
            j: int | None  # a robot; below also index.get's None
            for k in same.tolist():
                j, i = int(order[k]), int(order[k + 1])
                root = seen.setdefault(j, j)
                seen[i] = root
                out.append(Violation("vertex", i, t, f"is on {names[b[i]]} with another robot", other=root))
            # edge conflicts: i goes u -> v while j goes v -> u
            moving = np.flatnonzero(valid & (a != b))
            if len(moving):
                keys = a[moving] * self.n + b[moving]
                index = {k: int(i) for k, i in zip(keys.tolist(), moving.tolist())}
                for k, i in zip((b[moving] * self.n + a[moving]).tolist(), moving.tolist()):
                    j = index.get(k)
                    if j is not None and i < j:
                        out.append(
                            Violation("edge", i, t, f"swaps places with another robot along {names[a[i]]} <-> {names[b[i]]}", other=j)
                        )
            if full():
                return out[:limit]
        if goals is not None:
            last = plan[-1]
            for i in np.flatnonzero(last != goals).tolist():
                out.append(Violation("goal not reached", i, len(plan) - 1, f"ends at {name(last[i])}, not at its goal {names[goals[i]]}"))
        return out if limit is None else out[:limit]
