"""Reading line-oriented inputs: pairs to route, trip logs.

Lines end at ``\\n`` (or ``\\r\\n``) only, never at ``\\f``, ``\\x85`` or U+2028, so the line numbers in
messages are the ones an editor shows. CSV and TSV follow the csv module's quoting (a quoted field
may hold the delimiter, quotes and line breaks) with no limit on a field's length.

Pairs come in three shapes, told apart by the first line that is not blank or a ``#`` comment
(or set with ``--pairs-format``):

- ``lines``: ``START<TAB>GOAL`` per line (whitespace-separated when the line has no tab);
- ``csv`` / ``tsv``: a header naming ``start`` and ``goal`` columns and optionally ``via`` (stops
  joined by ``>``), as ``qroute route --format csv|tsv`` writes it;
- ``json``: JSON lines with ``start``, ``goal`` and optionally ``via`` (a list of names), as
  ``qroute route --format json`` writes them.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from qroute.errors import InputError, shown

ROUTE_JOIN = ">"  # stops in a csv/tsv route field: L9>L8>L5>L2>L1
PAIRS_FORMATS = ("auto", "lines", "csv", "tsv", "json")


def join_stops(names: Sequence[str]) -> str:
    return ROUTE_JOIN.join(name.replace("\\", "\\\\").replace(ROUTE_JOIN, "\\" + ROUTE_JOIN) for name in names)


def split_stops(field: str) -> list[str]:
    """The names of a ``>``-joined field, escapes undone (the inverse of ``join_stops``)."""
    if not field:
        return []
    names, current, escaped = [], [], False
    for ch in field:
        if escaped:
            current.append(ch)
            escaped = False
        elif ch == "\\":
            escaped = True
        elif ch == ROUTE_JOIN:
            names.append("".join(current))
            current = []
        else:
            current.append(ch)
    if escaped:
        current.append("\\")
    names.append("".join(current))
    return names


@dataclass(frozen=True)
class Pair:
    line: int  # where it stands in the input (1-based)
    start: str
    goal: str
    via: tuple[str, ...] = ()


def split_lines(text: str) -> list[str]:
    """Lines ended by ``\\n`` (a ``\\r`` before it is part of the ending), nothing else."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [line[:-1] if line.endswith("\r") else line for line in lines]


def _physical_lines(text: str) -> Iterator[str]:
    start = 0
    while start < len(text):
        end = text.find("\n", start)
        if end < 0:
            yield text[start:]
            return
        yield text[start : end + 1]
        start = end + 1


def csv_records(text: str, delimiter: str, source: str) -> Iterator[tuple[int, list[str]]]:
    """Each CSV record with the number of the line it starts on; blank lines are skipped."""
    for first, fields, _ in _records(text, delimiter, source, track_quotes=False):
        yield first, fields


def quoted_csv_records(text: str, delimiter: str, source: str) -> Iterator[tuple[int, list[str], list[bool]]]:
    """As ``csv_records``, with whether each field was quoted: a quoted field is kept exactly as it
    is (leading and trailing spaces, U+2028, a leading ``#``), an unquoted one may be trimmed."""
    yield from _records(text, delimiter, source, track_quotes=True)


def _records(text: str, delimiter: str, source: str, track_quotes: bool) -> Iterator[tuple[int, list[str], list[bool]]]:
    """The records of ``text`` with their first line numbers, blank records skipped; with
    ``track_quotes``, whether each field was quoted (else all False, without the cost of finding out)."""
    seen: list[str] = []

    def recorded(lines: Iterator[str]) -> Iterator[str]:
        for line in lines:
            seen.append(line)
            yield line

    limit = csv.field_size_limit()
    csv.field_size_limit(max(limit, len(text) + 1))
    try:
        lines = _physical_lines(text)
        reader = csv.reader(recorded(lines) if track_quotes else lines, delimiter=delimiter, strict=True)
        first = 1
        while True:
            try:
                fields = next(reader)
            except StopIteration:
                return
            except csv.Error as exc:
                raise InputError(f"{source}:{reader.line_num}: not valid {'CSV' if delimiter == ',' else 'TSV'}: {exc}") from None
            if track_quotes:
                quoted = _quoted_fields("".join(seen), delimiter, len(fields))
                seen.clear()
            else:
                quoted = [False] * len(fields)
            if fields and any(f.strip() or q for f, q in zip(fields, quoted)):
                yield first, fields, quoted
            first = reader.line_num + 1
    finally:
        csv.field_size_limit(limit)


def _quoted_fields(raw: str, delimiter: str, count: int) -> list[bool]:
    """Which fields of one strict-CSV record (as read, so well formed) began with a quote."""
    flags: list[bool] = []
    i, n = 0, len(raw)
    while len(flags) < count:
        if i < n and raw[i] == '"':
            flags.append(True)
            i += 1
            while i < n:
                if raw[i] == '"':
                    if i + 1 < n and raw[i + 1] == '"':
                        i += 2
                        continue
                    i += 1
                    break
                i += 1
        else:
            flags.append(False)
        while i < n and raw[i] != delimiter and raw[i] not in "\r\n":
            i += 1
        if i < n and raw[i] == delimiter:
            i += 1
        else:
            break
    return flags + [False] * (count - len(flags))


def _content(lines: list[str]) -> Iterator[tuple[int, str]]:
    for number, line in enumerate(lines, start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            yield number, line


def detect_pairs_format(text: str) -> str:
    first = next(_content(split_lines(text)), None)
    if first is None:
        return "lines"
    line = first[1].lstrip("\ufeff").strip()
    if line.startswith("{"):
        return "json"
    delimiter = "\t" if "\t" in line else ","
    header = [f.strip().lower() for f in line.split(delimiter)]
    if "start" in header and "goal" in header:
        return "tsv" if delimiter == "\t" else "csv"
    return "lines"


def read_pairs(text: str, source: str, fmt: str = "auto") -> list[Pair]:
    """The pairs of ``text`` in input order, or an InputError naming the line."""
    if fmt == "auto":
        fmt = detect_pairs_format(text)
    if fmt == "json":
        return list(_json_pairs(text, source))
    if fmt in ("csv", "tsv"):
        return list(_table_pairs(text, source, "," if fmt == "csv" else "\t"))
    return list(_line_pairs(text, source))


def _line_pairs(text: str, source: str) -> Iterator[Pair]:
    for number, line in _content(split_lines(text)):
        fields = [f.strip() for f in (line.split("\t") if "\t" in line else line.split())]
        if len(fields) != 2 or not all(fields):
            raise InputError(f"{source}:{number}: expected 'START<TAB>GOAL', got {shown(line)}")
        yield Pair(number, fields[0], fields[1])


def _table_pairs(text: str, source: str, delimiter: str) -> Iterator[Pair]:
    records = ((n, f, q) for n, f, q in quoted_csv_records(text, delimiter, source) if q[0] or not f[0].lstrip().startswith("#"))
    header_line = next(records, None)
    if header_line is None:
        return
    number, header, _ = header_line
    columns = [h.strip().lstrip("\ufeff").lower() for h in header]
    missing = [c for c in ("start", "goal") if c not in columns]
    if missing:
        raise InputError(
            f"{source}:{number}: the header must name 'start' and 'goal' columns; it lacks {', '.join(repr(m) for m in missing)}"
        )
    at = {c: columns.index(c) for c in ("start", "goal", "via") if c in columns}
    for number, fields, quoted in records:
        if len(fields) != len(columns):
            raise InputError(f"{source}:{number}: expected {len(columns)} fields as in the header, got {len(fields)}")
        # a quoted name is exact (qroute quotes names with spaces at an end); an unquoted one is trimmed
        start, goal = (fields[c] if quoted[c] else fields[c].strip() for c in (at["start"], at["goal"]))
        if not start or not goal:
            raise InputError(f"{source}:{number}: the start and the goal must not be empty")
        via = tuple(split_stops(fields[at["via"]])) if "via" in at else ()
        yield Pair(number, start, goal, via)


def _json_pairs(text: str, source: str) -> Iterator[Pair]:
    for number, line in _content(split_lines(text)):
        try:
            obj = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            raise InputError(f"{source}:{number}: not a JSON object: {shown(line)}") from None
        if not isinstance(obj, dict):
            raise InputError(f"{source}:{number}: expected a JSON object with 'start' and 'goal', got {shown(line)}")
        start, goal, via = obj.get("start"), obj.get("goal"), obj.get("via", [])
        if not isinstance(start, str) or not isinstance(goal, str) or not start or not goal:
            raise InputError(f"{source}:{number}: 'start' and 'goal' must be location names (strings)")
        if via is None:
            via = []
        if not isinstance(via, list) or not all(isinstance(v, str) for v in via):
            raise InputError(f"{source}:{number}: 'via' must be a list of location names")
        yield Pair(number, start, goal, tuple(via))
