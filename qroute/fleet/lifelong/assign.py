"""Who gets which task: the stated assignment rules.

- ``greedy``: a robot that is free (at t = 0, or having just finished a task) takes the next
  task not yet assigned, in file order; once every task has been handed out, free robots wait.
- ``roundrobin`` (the competition's 2023 rule): robot k's j-th task (j = 0, 1, ...) is line
  (j * n + k) mod m of the task file, n robots and m tasks; tasks repeat, robots never run out.

Robots that are free at the same step choose in robot order.
"""

from __future__ import annotations

RULES = ("greedy", "roundrobin")


class Assigner:
    def __init__(self, rule: str, robots: int, tasks: int):
        if rule not in RULES:
            raise ValueError(rule)
        self.rule, self.n, self.m = rule, robots, tasks
        self.taken = [0] * robots  # tasks each robot has been given
        self.next_free = 0  # greedy: the next unassigned line

    def next(self, robot: int) -> int | None:
        """The line of the robot's next task, or None when none is left (greedy only)."""
        if self.rule == "roundrobin":
            line = (self.taken[robot] * self.n + robot) % self.m
        else:
            if self.next_free >= self.m:
                return None
            line = self.next_free
            self.next_free += 1
        self.taken[robot] += 1
        return line
