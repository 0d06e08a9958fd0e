"""Routing many pairs at once (``qroute route --pairs``): pairs resolved to locations, the direct
ones planned together, those with stops one by one; a pair that cannot be routed keeps its error."""

from __future__ import annotations

from dataclasses import dataclass

from qroute.errors import InputError, QrouteError, RouteError
from qroute.model.trained import Model
from qroute.routing.pairs import Pair
from qroute.routing.routes import Route, plan_route, plan_routes


@dataclass(frozen=True)
class PairRoute:
    """One pair's answer: its route, or the error that says why there is none."""

    start: int
    goal: int
    stops: tuple[int, ...]
    route: Route | None
    error: RouteError | None


def route_pairs(model: Model, pairs: list[Pair], source: str, via: tuple[str, ...] = ()) -> list[PairRoute]:
    """Every pair's route, in order. ``via`` are the stops of pairs that name none; an unknown
    location is an InputError naming ``source`` and the pair's line."""
    layout = model.layout
    default_stops = tuple(layout.index(v) for v in via)
    resolved: list[tuple[int, int, tuple[int, ...]]] = []
    for pair in pairs:
        try:
            stops = tuple(layout.index(v) for v in pair.via) if pair.via else default_stops
            resolved.append((layout.index(pair.start), layout.index(pair.goal), stops))
        except QrouteError as exc:
            raise InputError(f"{source}:{pair.line}: {exc}") from None
    results: list[Route | RouteError | None] = [None] * len(resolved)
    direct = [i for i, (_, _, stops) in enumerate(resolved) if not stops]
    for i, result in zip(direct, plan_routes(model, [resolved[i][:2] for i in direct])):
        results[i] = result
    for i, (a, b, stops) in enumerate(resolved):
        if stops:
            try:
                results[i] = plan_route(model, a, b, stops)
            except RouteError as exc:
                results[i] = exc
    return [
        PairRoute(a, b, stops, result if isinstance(result, Route) else None, result if isinstance(result, RouteError) else None)
        for (a, b, stops), result in zip(resolved, results)
    ]
