"""Output for machines: CSV, TSV, JSON and JSON lines, streamed row by row.

Listings (Q-values, rewards, batch routes, policies) are one row or one JSON object per line;
single results (a route, a check) are one JSON object. Floats are written with 9 significant
digits, enough to read a float32 Q-value back exactly.
"""

from __future__ import annotations

import csv
import json
from typing import IO, Any, Iterable, Sequence

from qroute.layout import Layout
from qroute.routes import Route

ROUTE_COLUMNS = ("start", "goal", "via", "hops", "distance", "route", "error")
ROUTE_JOIN = ">"  # stops in a csv/tsv route field: L9>L8>L5>L2>L1


def number(value: float) -> float | int:
    """A float as JSON should carry it: whole numbers as ints, others to float32 precision."""
    value = float(value)
    if value.is_integer() and abs(value) < 2**53:
        return int(value)
    return float(f"{value:.9g}")


def text_number(value: float) -> str:
    return f"{float(value):.9g}"


def route_record(layout: Layout, route: Route) -> dict[str, Any]:
    names = layout.names
    return {
        "start": names[route.start],
        "goal": names[route.goal],
        "via": [names[v] for v in route.via],
        "route": [names[s] for s in route.stops],
        "hops": route.hops,
        "distance": number(route.distance),
    }


def failed_route_record(start: str, goal: str, via: Sequence[str], error: str) -> dict[str, Any]:
    return {"start": start, "goal": goal, "via": list(via), "route": None, "hops": None, "distance": None, "error": error}


def route_row(record: dict[str, Any]) -> list[str]:
    route = record.get("route")
    return [
        record["start"],
        record["goal"],
        ROUTE_JOIN.join(record["via"]),
        "" if record.get("hops") is None else str(record["hops"]),
        "" if record.get("distance") is None else text_number(record["distance"]),
        ROUTE_JOIN.join(route) if route else "",
        record.get("error", ""),
    ]


class TableWriter:
    """Rows to csv or tsv (with a header), or to JSON lines (one object per row)."""

    def __init__(self, out: IO[str], fmt: str, columns: Sequence[str]):
        self.out, self.fmt, self.columns = out, fmt, tuple(columns)
        if fmt in ("csv", "tsv"):
            self.writer = csv.writer(out, delimiter="," if fmt == "csv" else "\t", lineterminator="\n")
            self.writer.writerow(self.columns)

    def row(self, values: Sequence[Any], record: dict[str, Any] | None = None) -> None:
        """One row; floats are formatted here. ``record`` replaces the JSON object if given."""
        if self.fmt == "json":
            obj = record if record is not None else {c: number(v) if isinstance(v, float) else v for c, v in zip(self.columns, values)}
            self.out.write(json_line(obj))
        else:
            self.writer.writerow([text_number(v) if isinstance(v, float) else v for v in values])

    def rows(self, rows: Iterable[Sequence[Any]]) -> None:
        for values in rows:
            self.row(values)


def json_line(obj: Any) -> str:
    return json.dumps(obj, ensure_ascii=False) + "\n"


def write_json(out: IO[str], obj: Any) -> None:
    out.write(json_line(obj))
