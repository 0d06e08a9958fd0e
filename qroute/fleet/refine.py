"""Improving a valid plan's sum of costs by large neighbourhood search (MAPF-LNS, Li et al. 2021).

Each round takes a few robots out of the plan (a robot with a large delay and robots whose paths
cross its own, or robots at random), replans them one by one, in random order, with a space-time
A* around everyone else's timed paths, and keeps the new paths only when their sum of arrivals is
smaller. The A*'s estimate of the moves left is the model's learned walk length to the goal (the
guidance); the rules are the fleet's: a move of the layout or a wait per step, no vertex or edge
conflict, and a robot that has arrived stays at its goal for good (so a robot may end only when no
other robot passes its goal later).

Every round draws from the one seeded generator, so the same plan and seed give the same
sequence of better plans; the deadline only decides how far along it the search gets.
"""

from __future__ import annotations

import heapq
import time

import numpy as np

MAX_POPS = 20_000  # a replanned robot's A* gives up after this many states (the round is undone)


class Refiner:
    def __init__(self, layout, goals: np.ndarray, steps: list[np.ndarray], rng: np.random.Generator, cand: np.ndarray):
        """``steps[i]`` (N,): the learned walk length to robot i's goal from every location."""
        self.n = layout.size
        self.goals = [int(g) for g in goals]
        self.steps = steps
        self.rng = rng
        self.moves = [[int(u) for u in row if u >= 0] for row in cand.tolist()]  # itself first, then its moves
        self.robots = len(self.goals)
        self._h: dict[int, list[int]] = {}

    def run(self, plan: np.ndarray, deadline: float, on_better=None, group: int = 8, rounds: int | None = None) -> np.ndarray:
        """Improve ``plan`` (T + 1, R) for ``rounds`` rounds (None: no end) or until ``deadline``;
        returns the best plan (same rules). ``self.finished``: the rounds were all done."""
        robots = self.robots
        paths = [self._trim(plan[:, i].tolist(), self.goals[i]) for i in range(robots)]
        occ: dict[int, int] = {}
        for i, p in enumerate(paths):
            self._reserve(occ, i, p)
        parked = {self.goals[i]: len(p) - 1 for i, p in enumerate(paths)}  # goal -> arrival (then held for good)
        lower = [int(self.steps[i][paths[i][0]]) for i in range(robots)]
        rng = self.rng
        group = max(1, min(group, robots))
        self.finished = False
        done = 0
        while True:
            if rounds is not None and done >= rounds:
                self.finished = True
                break
            if time.perf_counter() >= deadline:
                break
            done += 1
            delays = np.array([len(paths[i]) - 1 - lower[i] for i in range(robots)], dtype=np.float64)
            if delays.sum() <= 0:
                self.finished = True  # every robot on a shortest walk: nothing to gain
                break
            chosen = self._neighbourhood(paths, delays, group)
            old = {i: paths[i] for i in chosen}
            old_cost = sum(len(p) - 1 for p in old.values())
            for i in chosen:
                self._release(occ, i, paths[i])
                del parked[self.goals[i]]
            new: dict[int, list[int]] = {}
            ok = True
            for i in rng.permutation(chosen).tolist():
                reserved = max(len(p) for p in paths)
                horizon = reserved + len(old[i])  # no later than the others' paths and this robot's old path again
                found = self._astar(i, paths[i][0], occ, parked, reserved, horizon, deadline)
                if found is None:
                    ok = False
                    break
                new[i] = found
                self._reserve(occ, i, found)
                parked[self.goals[i]] = len(found) - 1
            new_cost = sum(len(p) - 1 for p in new.values())
            if ok and new_cost < old_cost:
                for i, p in new.items():
                    paths[i] = p
                if on_better is not None:
                    on_better(self._plan(paths))
            else:
                for i, p in new.items():
                    self._release(occ, i, p)
                    del parked[self.goals[i]]
                for i, p in old.items():
                    self._reserve(occ, i, p)
                    parked[self.goals[i]] = len(p) - 1
        return self._plan(paths)

    # ------------------------------------------------------------------------------------------

    def _neighbourhood(self, paths, delays: np.ndarray, group: int) -> list[int]:
        rng = self.rng
        if rng.random() < 0.5:
            return sorted(rng.choice(self.robots, size=group, replace=False).tolist())
        weights = delays / delays.sum()
        first = int(rng.choice(self.robots, p=weights))
        chosen = {first}
        # robots whose paths touch the first one's locations (at any time): likely in its way
        cells = set(paths[first])
        others = [j for j in rng.permutation(self.robots).tolist() if j not in chosen]
        for j in others:
            if len(chosen) >= group:
                break
            if not cells.isdisjoint(paths[j]):
                chosen.add(j)
        for j in others:
            if len(chosen) >= group:
                break
            chosen.add(j)
        return sorted(chosen)

    @staticmethod
    def _trim(path: list[int], goal: int) -> list[int]:
        end = len(path)
        while end > 1 and path[end - 1] == goal and path[end - 2] == goal:
            end -= 1
        return path[:end]

    def _reserve(self, occ: dict, i: int, path: list[int]) -> None:
        n = self.n
        for t, v in enumerate(path):
            occ[t * n + v] = i

    def _release(self, occ: dict, i: int, path: list[int]) -> None:
        n = self.n
        for t, v in enumerate(path):
            if occ.get(t * n + v) == i:
                del occ[t * n + v]

    def _plan(self, paths: list[list[int]]) -> np.ndarray:
        steps = max(len(p) for p in paths)
        out = np.empty((steps, len(paths)), dtype=np.int64)
        for i, p in enumerate(paths):
            out[: len(p), i] = p
            out[len(p) :, i] = p[-1]
        return out

    def _astar(self, i: int, start: int, occ: dict, parked: dict, reserved: int, horizon: int, deadline: float) -> list[int] | None:
        """The earliest-arriving path for robot i around the others (their timed paths ``occ``, and
        the goals they hold for good from their arrivals ``parked``), or None."""
        n, goal, moves = self.n, self.goals[i], self.moves
        h = self._h.get(i)
        if h is None:
            h = self._h[i] = self.steps[i].tolist()
        last = -1  # the last time another robot is on this robot's goal: it may end only after
        key: int | None  # a space-time key t*n + v; None ends the parent chain
        for key in range(goal, reserved * n + goal, n):
            if key in occ:
                last = key // n
        floor = last + 1  # no arrival before the goal is free for good
        queue = [(max(h[start], floor), 0, start)]
        parent: dict[int, int | None] = {start: None}  # key t*n + v -> previous key
        seen = {start}
        pops = 0
        while queue:
            f, t, v = heapq.heappop(queue)
            t = -t
            pops += 1
            if v == goal and t > last:
                path = []
                key = t * n + v
                while key is not None:
                    path.append(key % n)
                    key = parent[key]
                return path[::-1]
            if t >= horizon:
                continue
            if not pops & 1023 and (pops > MAX_POPS or time.perf_counter() > deadline):
                return None
            here = t * n + v
            nt = t + 1
            base = nt * n
            for u in moves[v]:
                key = base + u
                if key in seen:
                    continue
                holder = occ.get(key)
                if holder is not None:
                    continue  # vertex conflict
                since = parked.get(u)
                if since is not None and nt >= since:
                    continue  # another robot has arrived there for good
                if u != v:
                    j = occ.get(t * n + u)
                    if j is not None and occ.get(base + v) == j:
                        continue  # edge conflict: j goes u -> v as we go v -> u
                hu = h[u]
                if hu >= 1 << 28:
                    continue
                seen.add(key)
                parent[key] = here
                heapq.heappush(queue, (max(nt + hu, floor), -nt, u))
        return None
