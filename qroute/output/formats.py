"""Output for machines: CSV, TSV, JSON and JSON lines, streamed row by row.

Listings (Q-values, rewards, batch routes, policies) are one row or one JSON object per line;
single results (a route, a check) are one JSON object. Floats are written with 9 significant
digits, enough to read a float32 Q-value back exactly; route distances keep full float64 precision.

CSV and TSV follow the csv module's quoting: a field holding the delimiter, a quote, ``\\r`` or
``\\n``, with whitespace (U+2028 too) at an end, or starting with ``#`` is quoted (quotes doubled),
so any location name survives a round trip. JSON never holds
NaN or Infinity (invalid JSON): a value that is not finite is written as null.

In the ``route`` and ``via`` fields of csv/tsv route rows the stops are joined by ``>``; a name that
itself holds ``>`` or ``\\`` has them escaped as ``\\>`` and ``\\\\`` (``split_stops`` reads them back).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Sequence
from typing import IO, TYPE_CHECKING, Any

from qroute.output.text import UNSAFE, escape_text
from qroute.routing.pairs import ROUTE_JOIN, join_stops, split_stops  # noqa: F401 (the stops field, both ways)

if TYPE_CHECKING:
    from qroute.layouts.layout import Layout
    from qroute.routing.routes import Route

HEADINGS = {4: ("N", "E", "S", "W"), 8: ("N", "NE", "E", "SE", "S", "SW", "W", "NW")}

ROUTE_COLUMNS = ("start", "goal", "via", "hops", "distance", "route", "error")


def json_number(value: float) -> float | int | None:
    """A float as JSON should carry it: whole numbers as ints, others to float32 precision;
    None (JSON null) for NaN and infinities."""
    value = float(value)
    if not math.isfinite(value):
        return None
    if value.is_integer() and abs(value) < 2**53:
        return int(value)
    return float(f"{value:.9g}")


def exact_number(value: float) -> float | int | None:
    """A float64 as JSON should carry it at full precision (route distances)."""
    value = float(value)
    if not math.isfinite(value):
        return None
    if value.is_integer() and abs(value) < 2**53:
        return int(value)
    return value


def text_number(value: float) -> str:
    return f"{float(value):.9g}"


def route_record(names: Sequence[str], route: Route) -> dict[str, Any]:
    """A route as machines read it; ``names`` are the layout's location names (a tuple is fastest)."""
    return {
        "start": names[route.start],
        "goal": names[route.goal],
        "via": [names[v] for v in route.via],
        "route": [names[s] for s in route.stops],
        "hops": route.hops,
        "distance": exact_number(route.distance),
    }


def failed_route_record(start: str, goal: str, via: Sequence[str], error: str) -> dict[str, Any]:
    return {"start": start, "goal": goal, "via": list(via), "route": None, "hops": None, "distance": None, "error": error}


def route_row(record: dict[str, Any]) -> list[str]:
    route = record.get("route")
    distance = record.get("distance")
    return [
        record["start"],
        record["goal"],
        join_stops(record["via"]),
        "" if record.get("hops") is None else str(record["hops"]),
        "" if distance is None else (str(distance) if isinstance(distance, int) else repr(float(distance))),
        join_stops(route) if route else "",
        record.get("error", ""),
    ]


def quote_field(text: str, delimiter: str) -> str:
    """The field as csv/tsv writes it; quoted also when it has whitespace at an end or starts with
    ``#``, which a reader of hand-written files trims or takes for a comment (``qroute.routing.pairs``)."""
    if delimiter in text or '"' in text or "\n" in text or "\r" in text or text != text.strip() or text.startswith("#"):
        return '"' + text.replace('"', '""') + '"'
    return text


class TableWriter:
    """Rows to csv or tsv (with a header), or to JSON lines (one object per row)."""

    def __init__(self, out: IO[str], fmt: str, columns: Sequence[str], escape: bool | None = None):
        """``escape``: write csv/tsv fields with their control characters escaped
        (``qroute.output.text``); by default when ``out`` is a terminal, where people read them."""
        self.out, self.fmt, self.columns = out, fmt, tuple(columns)
        self.delimiter = "," if fmt == "csv" else "\t"
        self.escape = _is_terminal(out) if escape is None else escape
        if fmt in ("csv", "tsv"):
            self._write_fields(self.columns)

    def _write_fields(self, values: Sequence[Any]) -> None:
        texts = (_text(v) for v in values)
        if self.escape:
            texts = (escape_text(t) for t in texts)
        self.out.write(self.delimiter.join(quote_field(t, self.delimiter) for t in texts) + "\n")

    def row(self, values: Sequence[Any], record: dict[str, Any] | None = None) -> None:
        """One row; floats are formatted here. ``record`` replaces the JSON object if given."""
        if self.fmt == "json":
            obj = record if record is not None else {c: json_number(v) if isinstance(v, float) else v for c, v in zip(self.columns, values)}
            self.out.write(json_line(obj))
        else:
            self._write_fields(values)

    def rows(self, rows: Iterable[Sequence[Any]]) -> None:
        for values in rows:
            self.row(values)


def _is_terminal(out: IO[str]) -> bool:
    try:
        return bool(out.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return text_number(value) if math.isfinite(value) else ""
    return str(value)


def _finite(obj: Any) -> Any:
    """``obj`` with every float that is not finite replaced by None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def json_line(obj: Any) -> str:
    """One JSON line; besides what JSON escapes itself (C0 controls), DEL, C1 controls, line
    separators and bidi controls are written as ``\\uXXXX`` escapes: the same strings, safe on a terminal."""
    try:
        text = json.dumps(obj, ensure_ascii=False, allow_nan=False)
    except ValueError:  # a NaN or an infinity somewhere: null is what JSON can carry
        text = json.dumps(_finite(obj), ensure_ascii=False, allow_nan=False)
    return UNSAFE.sub(lambda m: f"\\u{ord(m.group()):04x}", text) + "\n"


def write_json(out: IO[str], obj: Any) -> None:
    out.write(json_line(obj))


def heading_names(layout: Layout) -> tuple[str, ...]:
    """The compass headings of a compass grid's moves, in CSR order within a location; () otherwise."""
    return HEADINGS.get(layout.headings, ())


def long_columns(layout: Layout, value: str) -> tuple[str, ...]:
    """The columns of a long per-move table; compass grids name each move's heading too."""
    return ("goal", "from", "heading", "to", value) if layout.headings else ("goal", "from", "to", value)


def long_rows(layout: Layout, goal: int, per_move: Any, stay: float | None) -> Iterator[tuple[Any, ...]]:
    """One row per move of a per-move table (Q-values, rewards) for ``goal``; the goal's stay last
    in its location's rows where there is one."""
    names = layout.names
    g = names[goal]
    values = per_move.tolist()
    targets = layout.targets.tolist()
    indptr = layout.indptr.tolist()
    headings = heading_names(layout)
    for s in range(layout.size):
        here = names[s]
        for m in range(indptr[s], indptr[s + 1]):
            if headings:
                yield g, here, headings[m - indptr[s]], names[targets[m]], float(values[m])
            else:
                yield g, here, names[targets[m]], float(values[m])
        if stay is not None and s == goal:
            yield g, here, here, stay
