"""PIBT (priority inheritance with backtracking, Okumura et al. 2019): one time step for all robots.

``Pibt.generate`` turns a configuration (where every robot is now) into the next one: robots, in
priority order, take their best free candidate (a move of the layout, directed, or staying), by
the ranks of ``guidance`` (the learned values, ties broken by the seeded generator); a robot that
wants a location another robot still stands on lends it its priority, and that robot must move
first, or the first one tries its next candidate. No two robots end on one location and no two
swap along one move. ``constraints`` (robot, location) fix some robots' next locations first, as
LaCAM's low-level search asks; the step fails (None) when those cannot all be kept.

The step is self-contained: ``step(positions, ranks, columns, priorities)`` plans one step with
whatever goals the rank rows say, so a lifelong run can call it step after step with new goals.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from qroute.layouts.layout import Layout


def candidate_matrix(layout: Layout) -> np.ndarray:
    """(N, 1 + max degree) int32: each location itself (a wait), then its moves' targets, -1 padding."""
    n = layout.size
    degrees = np.diff(layout.indptr)
    width = 1 + int(degrees.max(initial=0))
    cand = np.full((n, width), -1, dtype=np.int32)
    cand[:, 0] = np.arange(n)
    rows = np.repeat(np.arange(n), degrees)
    slots = np.arange(layout.move_count) - np.repeat(layout.indptr[:-1], degrees) + 1
    cand[rows, slots] = layout.targets
    return cand


class Pibt:
    def __init__(self, layout: Layout, rng: np.random.Generator):
        self.layout = layout
        self.rng = rng
        self.cand = candidate_matrix(layout)
        self.occ_now = [-1] * layout.size
        self.occ_next = [-1] * layout.size
        self.occupied = np.zeros(layout.size, dtype=bool)
        self._rows: dict = {}
        self.neighbours = [[int(u) for u in row[1:] if u >= 0 and u != v] for v, row in enumerate(self.cand.tolist())]
        # locations with 3 or more neighbours, none a dead end: two robots can always pass there
        degree = [len(n) for n in self.neighbours]
        self.roomy = [len(n) >= 3 and all(degree[u] > 1 for u in n) for n in self.neighbours]
        forward = set(zip(layout.sources.tolist(), layout.targets.tolist()))
        self.two_way = all((b, a) in forward for a, b in forward)  # the swap operation assumes two-way moves
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 20_000))

    def sorted_candidates(self, q_from: np.ndarray, ranks: np.ndarray, columns: np.ndarray) -> list[list[int]]:
        """Each robot's candidates, best first (ties at random), -1 entries at the end."""
        c = self.cand[q_from]
        keys = ranks[columns[:, None], np.maximum(c, 0)].astype(np.float64)
        # ties: a location no other robot stands on first (fewer pushes), then at random
        occupied = self.occupied
        occupied[q_from] = True
        taken = occupied[np.maximum(c, 0)]
        taken[:, 0] = False
        occupied[q_from] = False
        keys += 0.5 * taken + 0.49 * self.rng.random(c.shape)
        keys[c < 0] = np.inf
        return np.take_along_axis(c, np.argsort(keys, axis=1), axis=1).tolist()

    def step(
        self,
        positions: np.ndarray,
        ranks: np.ndarray,
        columns: np.ndarray,
        priorities: np.ndarray,
        steps: np.ndarray | None = None,
        goals: np.ndarray | None = None,
    ) -> np.ndarray:
        """The next configuration from ``positions``, robots taken in decreasing ``priorities``;
        ``ranks``/``columns`` (and ``steps``/``goals`` for the swap operation) say each robot's
        current goal, so a lifelong run passes new rows as goals change. Never fails without
        constraints: a robot that cannot move waits."""
        order = np.argsort(-priorities, kind="stable").tolist()
        nxt = self.generate(positions, order, ranks, columns, (), steps, None if goals is None else np.asarray(goals).tolist())
        return np.asarray(nxt, dtype=positions.dtype)

    def generate(
        self,
        q_from_np: np.ndarray,
        order: list[int],
        ranks: np.ndarray,
        columns: np.ndarray,
        constraints: Sequence[tuple[int, int]] = (),
        steps: np.ndarray | None = None,
        goals: list[int] | None = None,
    ) -> list[int] | None:
        """The next configuration (a list, one location per robot), or None when the constraints fail.

        With ``steps`` ((G, N) learned walk lengths, rows as ``ranks``) and ``goals``, on layouts
        whose moves all go both ways, PIBT's swap operation (LaCAM3, Okumura 2024) lets two robots
        that must pass each other in a corridor do so: the first backs off, pulling the other
        along, until a side location lets them swap."""
        cands = self.sorted_candidates(q_from_np, ranks, columns)
        swapping = steps is not None and goals is not None and self.two_way  # the swap needs both
        if swapping:
            assert steps is not None and goals is not None  # swapping is only set with both
            nbrs = self.neighbours
            rows = self._rows.get(id(steps))
            if rows is None:  # one memoryview per goal row: quick scalar reads
                rows = self._rows[id(steps)] = (
                    steps,
                    [
                        memoryview(np.ascontiguousarray(r, dtype=np.int32))  # type: ignore[arg-type]
                        for r in steps
                    ],
                )  # numpy's stubs give ndarray __buffer__ only for Python >= 3.12
            rows = rows[1]
            by_robot = [rows[c] for c in columns.tolist()]
            roomy = self.roomy

            def dist(a: int, v: int) -> int:
                return by_robot[a][v]

            def parked(u: int) -> bool:  # a dead end held by a robot at its goal: nothing pulls into it
                a = occ_now[u]
                return len(nbrs[u]) == 1 and a != -1 and goals[a] == u

            def swap_required(pusher: int, puller: int, v_pusher: int, v_puller: int) -> bool:
                d_pusher = by_robot[pusher]
                if roomy[v_puller] and d_pusher[v_puller] < d_pusher[v_pusher]:
                    return False  # room to pass right there (the first round of the loop below)
                while d_pusher[v_puller] < d_pusher[v_pusher]:
                    count, nxt = len(nbrs[v_puller]), -1
                    for u in nbrs[v_puller]:
                        if u == v_pusher or parked(u):
                            count -= 1
                        else:
                            nxt = u
                    if count >= 2:
                        return False  # room to pass here
                    if count <= 0:
                        break
                    v_pusher, v_puller = v_puller, nxt
                d_puller = by_robot[puller]
                return d_puller[v_pusher] < d_puller[v_puller] and (d_pusher[v_pusher] == 0 or d_pusher[v_puller] < d_pusher[v_pusher])

            def swap_possible(v_pusher: int, v_puller: int) -> bool:
                origin = v_pusher
                while v_puller != origin:
                    count, nxt = len(nbrs[v_puller]), -1
                    for u in nbrs[v_puller]:
                        if u == v_pusher or parked(u):
                            count -= 1
                        else:
                            nxt = u
                    if count >= 2:
                        return True
                    if count <= 0:
                        return False
                    v_pusher, v_puller = v_puller, nxt
                return False

            def swap_partner(i: int) -> int:
                here, best = q_from[i], cands[i][0]
                if best == here:
                    return -1
                j = occ_now[best]
                if j != -1 and q_to[j] == -1 and swap_required(i, j, here, best) and swap_possible(best, here):
                    return j
                for u in nbrs[here]:
                    k = occ_now[u]
                    if k == -1 or u == best:
                        continue
                    if swap_required(k, i, here, best) and swap_possible(best, here):
                        return k
                return -1

        q_from = q_from_np.tolist()
        occ_now, occ_next = self.occ_now, self.occ_next
        q_to = [-1] * len(q_from)
        for i, v in enumerate(q_from):
            occ_now[v] = i
        failed = False
        fixed = set()
        try:
            for i, v in constraints:
                if occ_next[v] != -1:
                    return None  # vertex conflict between constraints
                j = occ_now[v]
                if j != -1 and j != i and q_to[j] == q_from[i]:
                    return None  # swap between constraints
                q_to[i] = v
                occ_next[v] = i
                fixed.add(i)

            def pibt(i: int) -> bool:
                nonlocal failed
                here = q_from[i]
                options = cands[i]
                partner = swap_partner(i) if swapping else -1
                if partner != -1:
                    options = [u for u in options if u >= 0][::-1]  # back off, pulling the partner along
                for first, u in enumerate(options):
                    if u < 0:
                        break
                    if occ_next[u] != -1:
                        continue
                    k = occ_now[u]
                    if k != -1 and q_to[k] == here:
                        continue  # k is moving onto i's location: a swap
                    occ_next[u] = i
                    q_to[i] = u
                    if k != -1 and k != i and q_to[k] == -1 and not pibt(k):
                        continue
                    if first == 0 and partner != -1 and q_to[partner] == -1 and occ_next[here] == -1:
                        q_to[partner] = here  # the partner follows into i's location
                        occ_next[here] = partner
                    return True
                if occ_next[here] in fixed:
                    failed = True  # a constraint holds i's location: no valid step from here
                # otherwise the location is free, or held by the robot that pushed i (which moves on)
                occ_next[here] = i
                q_to[i] = here
                return False

            for i in order:
                if q_to[i] == -1 and not pibt(i):
                    return None
            return None if failed else q_to
        finally:
            for v in q_from:
                occ_now[v] = -1
            for v in q_to:
                if v >= 0:
                    occ_next[v] = -1
