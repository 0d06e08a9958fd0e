"""Traffic-flow guide paths for the rotation model (Chen, Harabor, Li, Stuckey, AAAI 2024, "Traffic
flow optimisation for lifelong multi-agent path finding"; the 2024 League of Robot Runners start
kit's default planner).

Why: with headings, one-step PIBT over each robot's own shortest distance sends the fleet down the
same few routes, and robots meet face to face in the middle of the map; a robot must turn before it
can give way, which one step ahead PIBT cannot plan. Guide paths that avoid each other's traffic
spread the fleet out and keep opposite streams apart.

What: when a robot gets a new errand (and every ``REPLAN`` steps, staggered over the robots) it
gets a guide path over (cell, heading) states (``cell * 4 + heading``, as in
qroute.fleet.lifelong.headings) from where it stands to its goal, by an A* whose turn costs 1 and
whose forward move u -> v costs 1 + ``VERTEX`` x (how many other robots' guide paths enter v) +
``CONTRA`` x (how many other guide paths move v -> u), the marginal costs of Chen et al.'s
vertex-congestion and contraflow terms. The counts are kept incrementally: a robot's old path's
counts are taken away before its search and its new path's added after.

PIBT (qroute.fleet.lifelong.headings.HeadingPibt) then ranks a robot's candidates by the distance
to go *via its guide path*: for each state, the least over the path's states p_i of (steps from the
state to p_i + steps left along the path from p_i), over every forward move and turn (a value
iteration seeded with those offsets, vectorised). On the path this is the steps left; off it, the
way back to the path and on.

The learned values' part: the A* heuristic is the learned heading-aware distance
(qroute.fleet.lifelong.headings.HeadingGuidance: the turns and the moves the learned values rank as
improving), so among routes of equal cost the search follows the ones the learned values prefer,
and with no traffic it returns a route of the learned distance's length wherever the learned routes are
shortest (as on the maps measured).
"""

from __future__ import annotations

import heapq

import numpy as np

from qroute.fleet.lifelong.headings import FAR, HeadingGuidance

VERTEX = 1.0  # weight of the vertex-congestion term: other guide paths entering the cell
CONTRA = 1.0  # weight of the contraflow term: other guide paths making the opposite move
OFF_PATH = 2  # in the distance PIBT follows, a step off the guide path costs this much (one along it: 1)
NONE = 1 << 40  # not reached
REPLAN = 0  # every robot's guide path is searched again every REPLAN steps (0: only at a new errand)


class FlowGuide:
    """Every robot's guide path and the fleet's flow counts; ``assign`` gives a robot a new path and
    returns its distance to go via that path over every state."""

    def __init__(self, heading_guide: HeadingGuidance, robots: int, vertex: float = VERTEX, contra: float = CONTRA):
        self.heading_guide = heading_guide
        ahead = heading_guide.ahead
        self.n = n = len(ahead)
        self.ahead = ahead.tolist()
        self.ahead_s = np.where(ahead >= 0, ahead, n)
        self.exists = (ahead >= 0)[None]
        self.vertex, self.contra = vertex, contra
        self.entering = [0] * n  # guide paths entering each cell
        self.moving = [0] * (4 * n)  # guide paths moving out of cell u in heading h, at u * 4 + h
        self.paths: list[list[int]] = [[] for _ in range(robots)]

    def counts(self, path: list[int], sign: int) -> None:
        """Add (sign 1) or take away (sign -1) a path's flow counts."""
        for s, nxt in zip(path, path[1:]):
            if s >> 2 != nxt >> 2:
                self.entering[nxt >> 2] += sign
                self.moving[s] += sign

    def assign(self, robot: int, state: int, goal: int) -> np.ndarray:
        """A new guide path for ``robot`` at ``state`` to ``goal``; (4N,) int32 distance to go via it."""
        self.counts(self.paths[robot], -1)
        path = self.search(state, goal)
        self.paths[robot] = path
        self.counts(path, 1)
        return self.via(path, goal)

    def search(self, start: int, goal: int) -> list[int]:
        """The cheapest path of states from ``start`` to a state on ``goal`` under the flow costs
        (A*, the learned heading-aware distance as the heuristic)."""
        h = self.heading_guide.dist(goal).tolist()
        ahead, entering, moving = self.ahead, self.entering, self.moving
        vertex, contra = self.vertex, self.contra
        best = {start: 0.0}
        came: dict[int, int] = {}
        closed: set[int] = set()
        heap = [(float(h[start]), 0, start)]
        count = 0
        while heap:
            _, _, s = heapq.heappop(heap)
            v, d = s >> 2, s & 3
            if v == goal:
                break
            if s in closed:
                continue
            closed.add(s)
            g = best[s]
            u = ahead[v][d]
            steps = [(v * 4 + ((d + 1) & 3), g + 1.0), (v * 4 + ((d + 3) & 3), g + 1.0)]
            if u >= 0:
                steps.append((u * 4 + d, g + 1.0 + vertex * entering[u] + contra * moving[u * 4 + ((d + 2) & 3)]))
            for nxt, new in steps:
                old = best.get(nxt)
                if old is None or new < old:
                    best[nxt] = new
                    came[nxt] = s
                    count += 1
                    heapq.heappush(heap, (new + h[nxt], count, nxt))
        else:
            return [start]  # no route (a cell cut off): stay
        path = [s]
        while s != start:
            s = came[s]
            path.append(s)
        return path[::-1]

    def via(self, path: list[int], goal: int) -> np.ndarray:
        """(4N,) int32: for each state, the cost to go when a step along the guide path costs 1 and
        any other step (forward move or turn) costs ``OFF_PATH`` (a value iteration, vectorised)."""
        n, off = self.n, OFF_PATH
        states = np.asarray(path, dtype=np.int64)
        cells, heads = states >> 2, states & 3
        fwd_cost = np.full((n, 4), off, dtype=np.int64)
        cw_cost = np.full((n, 4), off, dtype=np.int64)  # turning from heading h to h + 1
        ccw_cost = np.full((n, 4), off, dtype=np.int64)  # to h - 1
        if len(path) > 1:
            a, b = states[:-1], states[1:]
            moved = cells[:-1] != cells[1:]
            fwd_cost[cells[:-1][moved], heads[:-1][moved]] = 1
            cw = ~moved & (heads[1:] == (heads[:-1] + 1) % 4)
            cw_cost[a[cw] >> 2, a[cw] & 3] = 1
            ccw = ~moved & ~cw
            ccw_cost[a[ccw] >> 2, a[ccw] & 3] = 1
            del b
        fwd_cost[~self.exists[0]] = NONE
        val = np.full((n + 1, 4), NONE, dtype=np.int64)
        val[goal] = 0
        ahead_s, columns = self.ahead_s, np.arange(4)[None, :]
        while True:
            new = np.minimum(val[ahead_s, columns] + fwd_cost, np.roll(val[:n], -1, axis=1) + cw_cost)
            np.minimum(new, np.roll(val[:n], 1, axis=1) + ccw_cost, out=new)
            np.minimum(new, val[:n], out=new)
            np.minimum(new, NONE, out=new)
            if np.array_equal(new, val[:n]):
                break
            val[:n] = new
        out = val[:n]
        out[out >= NONE] = FAR
        return out.reshape(4 * n).astype(np.int32)
