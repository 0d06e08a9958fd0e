"""Judging a model against a MovingAI scenario file: every line routed with the model's greedy
policy and its length compared with the line's optimal length (``qroute check --scenarios``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

from qroute.errors import RouteError
from qroute.layouts.layout import Layout
from qroute.layouts.scenarios import Problem, Scenario
from qroute.model.trained import Model
from qroute.routing.routes import plan_routes

RELATIVE_TOLERANCE = 1e-6  # the files give 8 decimals


@dataclass(frozen=True)
class LineResult:
    problem: Problem
    length: float | None  # None: not routed
    error: str | None  # why it was not routed

    @property
    def gap(self) -> float | None:
        return None if self.length is None else self.length - self.problem.optimal

    @property
    def matched(self) -> bool:
        gap = self.gap
        return gap is not None and abs(gap) <= RELATIVE_TOLERANCE * max(1.0, self.problem.optimal)


def check_scenario(model: Model, scenario: Scenario) -> list[LineResult]:
    """Route every problem with ``model`` (its greedy policy, all problems at once) and measure it."""
    routes = plan_routes(model, [(p.start, p.goal) for p in scenario.problems])
    weighted = model.layout.weighted
    results = []
    for problem, route in zip(scenario.problems, routes):
        if isinstance(route, RouteError):
            results.append(LineResult(problem, None, str(route)))
        else:
            results.append(LineResult(problem, route.distance if weighted else float(route.hops), None))
    return results


def scenario_report(layout: Layout, results: list[LineResult], worst: int = 5) -> dict:
    """The JSON-ready summary of a scenario check: ``lines``, ``matched``, ``worst_gap`` (the largest
    gap between a routed line's length and its optimal length, None when nothing was routed),
    ``worst_lines`` (the worst unmatched routed lines, worst first) and ``unroutable``."""
    names = layout.names
    routed = [r for r in results if r.length is not None]  # their gap is a float
    unmatched = sorted((r for r in routed if not r.matched), key=lambda r: -abs(cast(float, r.gap)))
    return {
        "lines": len(results),
        "matched": sum(r.matched for r in results),
        "worst_gap": max((abs(cast(float, r.gap)) for r in routed), default=None),
        "worst_lines": [
            {
                "line": r.problem.line,
                "start": names[r.problem.start],
                "goal": names[r.problem.goal],
                "length": r.length,
                "optimal": r.problem.optimal,
            }
            for r in unmatched[:worst]
        ],
        "unroutable": [
            {"line": r.problem.line, "start": names[r.problem.start], "goal": names[r.problem.goal], "error": r.error}
            for r in results
            if r.length is None
        ],
    }
