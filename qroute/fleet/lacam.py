"""LaCAM* (Okumura 2023): an anytime, complete search over configurations, PIBT generating them.

A high-level node is a configuration (one location per robot). Each keeps a low-level tree of
constraints ("robot i goes to u next"), grown one robot at a time in the node's priority order;
each constraint set popped from it asks PIBT for a successor configuration that keeps those
constraints. The high level is a depth-first stack, so the first solution comes fast (usually
PIBT alone reaches the goals); every configuration is remembered once, and because every
constraint set of a node is eventually tried, the search is complete: it finds a plan whenever
one exists, and says so when none does.

Then it improves the plan (the "*"): a configuration met again rewires the known graph with a
Dijkstra pass over the costs (sum of loss: a robot pays each step it is not staying at its goal),
and nodes whose cost plus the lower bound (sum of exact distances) cannot beat the best plan are
pruned. When the stack runs empty with a plan in hand the plan is optimal for the sum of loss.

The search stops at ``deadline`` (perf_counter seconds) or on Ctrl-C, keeping the best plan.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from qroute.fleet.pibt import Pibt

RESTART_RATE = 0.001  # LaCAM*'s random restarts from the initial node, after a known configuration
MEMORY_BUDGET = 1 << 30  # bytes of configurations kept (about 10 per robot per node): the search stops there


class Node:
    __slots__ = ("f", "g", "h", "key", "neighbors", "order", "parent", "prio", "tree")

    def __init__(self, key: bytes, parent, g: int, h: int, prio: np.ndarray, order: np.ndarray):
        self.key = key
        self.parent = parent
        self.neighbors: dict = {}
        self.g = g
        self.h = h
        self.f = g + h
        self.prio = prio
        self.order = order
        self.tree: deque[tuple | None] = deque([None])  # low-level nodes: (parent, robot, location, depth); None = no constraint


@dataclass
class SearchResult:
    plan: np.ndarray | None  # (T + 1, R) locations, or None
    optimal: bool = False  # the stack ran empty with a plan: optimal for the sum of loss
    unsolvable: bool = False  # the stack ran empty without one
    interrupted: bool = False  # Ctrl-C
    nodes: int = 0  # high-level configurations generated
    first_seconds: float | None = None  # time to the first plan
    seconds: float = 0.0
    improvements: list = field(default_factory=list)  # (seconds, sum of loss) of each better plan
    best_attempt: int = 0  # robots at their goals in the best configuration seen
    deadline: float | None = None  # the deadline once the first plan moved it closer (improve_seconds)
    finished: bool = False  # the improvement ended by itself (its budget spent), not by the clock
    out_of_memory: bool = False  # the search stopped at MEMORY_BUDGET


class Lacam:
    def __init__(
        self,
        layout,
        starts: np.ndarray,
        goals: np.ndarray,
        ranks: np.ndarray,
        columns: np.ndarray,
        bounds: np.ndarray,
        bound_columns: np.ndarray,
        learned_steps: np.ndarray,
        rng: np.random.Generator,
        steps_table: np.ndarray | None = None,
    ):
        """``ranks``/``columns``: the guidance rows and each robot's row; ``bounds`` (N, G) exact hop
        distances with ``bound_columns`` (the lower bounds, for pruning only); ``learned_steps`` (R,)
        the greedy walk's length from each start, for the initial priorities; ``steps_table`` (G, N)
        the walk lengths from everywhere (rows as ``ranks``), for PIBT's swap operation."""
        self.layout = layout
        self.starts = np.asarray(starts, dtype=np.int32)
        self.goals = np.asarray(goals, dtype=np.int32)
        self.ranks = ranks
        self.columns = np.asarray(columns, dtype=np.int64)
        self.bounds = bounds
        self.bound_columns = np.asarray(bound_columns, dtype=np.int64)
        self.rng = rng
        self.steps_table = steps_table
        self.goal_list = self.goals.tolist()
        self.pibt = Pibt(layout, rng)
        self.cand = self.pibt.cand
        self.robots = len(self.starts)
        self.goal_key = self.goals.tobytes()
        steps = np.minimum(np.asarray(learned_steps, dtype=np.float64), layout.size)
        self.init_prio = (steps / max(1, self.robots)).astype(np.float32)
        self.order_dtype = np.int16 if self.robots < 32_768 else np.int32

    # ------------------------------------------------------------------------------------------

    def _h(self, config: np.ndarray) -> int:
        return int(self.bounds[config, self.bound_columns].sum())

    def _cost(self, a: np.ndarray, b: np.ndarray) -> int:
        goals = self.goals
        return int(self.robots - np.count_nonzero((a == goals) & (b == goals)))

    def _node(self, config: np.ndarray, parent: Node | None, prio: np.ndarray, g: int) -> Node:
        order = np.argsort(-prio, kind="stable").astype(self.order_dtype)
        return Node(config.tobytes(), parent, g, self._h(config), prio, order)

    def _config(self, node: Node) -> np.ndarray:
        return np.frombuffer(node.key, dtype=np.int32)

    def _plan(self, node: Node) -> np.ndarray:
        configs = []
        while node is not None:
            configs.append(self._config(node))
            node = node.parent
        return np.array(configs[::-1], dtype=np.int64)

    # ------------------------------------------------------------------------------------------

    def search(
        self,
        deadline: float,
        on_plan=None,
        stop_at_first: bool = False,
        nodes_after_first: int | None = None,
        improve_seconds: float | None = None,
    ) -> SearchResult:
        """Search until ``deadline`` (perf_counter), the proof of optimality, or Ctrl-C.
        ``on_plan(result)`` hears of every better plan. ``nodes_after_first``: stop once so many
        configurations more than at the first plan are known (the search is left unfinished)."""
        started = time.perf_counter()
        result = SearchResult(None)
        goals = self.goals
        root = self._node(self.starts, None, self.init_prio, 0)
        explored: dict[bytes, Node] = {root.key: root}
        stack: list[Node] = [root]
        goal_node: Node | None = None
        result.best_attempt = int(np.count_nonzero(self.starts == goals))
        rng = self.rng
        cand = self.cand
        check_every = 0
        stop_nodes = None
        max_nodes = max(1000, MEMORY_BUDGET // (10 * self.robots + 400))

        def improved(node: Node) -> None:
            result.plan = self._plan(node)
            now = time.perf_counter() - started
            if result.first_seconds is None:
                result.first_seconds = now
            result.improvements.append((now, node.g))
            if on_plan is not None:
                on_plan(result)

        def rewire(origin: Node) -> None:
            nonlocal goal_node
            queue = deque([origin])
            better_goal = False
            while queue:
                frm = queue.popleft()
                for to, cost in frm.neighbors.items():
                    g = frm.g + cost
                    if g < to.g:
                        to.g = g
                        to.f = g + to.h
                        to.parent = frm
                        queue.append(to)
                        if to is goal_node:
                            better_goal = True
                        if goal_node is not None and to.f < goal_node.f:
                            stack.append(to)
            if better_goal:
                assert goal_node is not None  # better_goal: some node was goal_node
                improved(goal_node)

        try:
            while stack:
                check_every += 1
                if check_every >= 16:
                    check_every = 0
                    if time.perf_counter() >= deadline:
                        break
                    if stop_nodes is not None and len(explored) >= stop_nodes:
                        break
                    if len(explored) >= max_nodes:
                        result.out_of_memory = True
                        break
                node = stack[-1]
                if goal_node is None and node.key == self.goal_key:
                    goal_node = node
                    improved(node)
                    if nodes_after_first is not None:
                        stop_nodes = len(explored) + nodes_after_first
                    if improve_seconds is not None:
                        deadline = min(deadline, time.perf_counter() + improve_seconds)
                        result.deadline = deadline
                    if stop_at_first:
                        break
                if goal_node is not None and node.f >= goal_node.g:
                    stack.pop()
                    continue
                if not node.tree:
                    stack.pop()
                    continue
                low = node.tree.popleft()
                config = self._config(node)
                depth = 0 if low is None else low[3]
                if depth < self.robots:
                    robot = int(node.order[depth])
                    options = cand[config[robot]]
                    options = options[options >= 0]
                    for u in rng.permutation(options).tolist():
                        node.tree.append((low, robot, u, depth + 1))
                constraints: list[tuple[int, int]] = []
                while low is not None:
                    constraints.append((low[1], low[2]))
                    low = low[0]
                constraints.reverse()
                nxt = self.pibt.generate(
                    config, node.order.tolist(), self.ranks, self.columns, constraints, self.steps_table, self.goal_list
                )
                if nxt is None:
                    continue
                new = np.asarray(nxt, dtype=np.int32)
                key = new.tobytes()
                known = explored.get(key)
                cost = self._cost(config, new)
                if known is not None:
                    node.neighbors[known] = cost
                    rewire(node)
                    target = root if rng.random() < RESTART_RATE else known
                    if goal_node is None or target.f < goal_node.f:
                        stack.append(target)
                    continue
                prio = np.where(new != goals, node.prio + 1, node.prio - np.floor(node.prio)).astype(np.float32)
                child = self._node(new, node, prio, node.g + cost)
                node.neighbors[child] = cost
                explored[key] = child
                result.nodes = len(explored)
                at_goal = int(np.count_nonzero(new == goals))
                if at_goal > result.best_attempt:
                    result.best_attempt = at_goal
                if goal_node is None or child.f < goal_node.f:
                    stack.append(child)
            else:
                if goal_node is not None:
                    result.optimal = True
                else:
                    result.unsolvable = True
        except KeyboardInterrupt:
            result.interrupted = True
        result.nodes = len(explored)
        result.seconds = time.perf_counter() - started
        return result
