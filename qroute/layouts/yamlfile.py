"""Reading a YAML layout safely, remembering where each value stands in the file.

The document is built here from PyYAML's event stream (``yaml.parse``, which is iterative), not
with ``yaml.compose`` (which recurses and expands nothing itself but lets aliases multiply): so the
nesting depth and the number of values after alias expansion are checked as the events arrive,
before anything big is built, and a recursive alias is refused instead of looping.

Scalars are read as people write them (close to YAML 1.2's core schema): ``1e3``, ``1.0e3`` and
``1_000`` are numbers, ``010`` is ten, ``0x1f`` and ``0o17`` are hexadecimal and octal, numbers too
large for a float are kept as numbers (the layout refuses them as out of range). Every scalar also
keeps the text the user typed, so ``007`` stays ``007`` when it is a name. Explicit tags are checked
(``!!int 'abc'`` is refused), and tags outside YAML's standard scalar and collection tags are
refused. Syntax errors name the line and column of the mistake, quote the line with a caret under
it, and give a hint for the common mistakes.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple, NoReturn

import yaml

from qroute.errors import LayoutError, shown

MAX_DEPTH = 32  # a layout needs 4 levels (adjacency -> location -> neighbour -> distance)
MAX_VALUES = 2_000_000  # scalars and collections, counting every alias expansion

_Parser = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_STANDARD = "tag:yaml.org,2002:"


class Mark(NamedTuple):
    line: int  # 1-based; for a collection that is a mapping's value, the line of its key
    column: int  # 1-based
    text: str | None  # a scalar as typed (after unquoting); None for collections
    style: str | None  # a scalar's style: None (plain), "'", '"', "|" or ">"
    last_line: int  # the line the value ends on
    key_line: int = 0  # for a mapping's value, the line of its key


@dataclass
class Document:
    """A YAML document as plain values, remembering where each value stands in the file."""

    value: Any
    path: str
    marks: dict[tuple, Mark] = field(default_factory=dict)  # path in the document -> Mark
    aliases: dict[tuple, tuple] = field(default_factory=dict)  # path of an alias -> path of its anchor

    def _written(self, at: tuple) -> tuple:
        """Where the value at ``at`` was written: inside an alias, the path under its anchor (anchors
        come before their aliases, so this ends)."""
        rewritten = True
        while rewritten:
            rewritten = False
            for cut in range(len(at), 0, -1):
                anchor = self.aliases.get(at[:cut])
                if anchor is not None:
                    at, rewritten = anchor + at[cut:], True
                    break
        return at

    def mark(self, at: tuple = ()) -> Mark | None:
        """The mark of the value at ``at``, or of its closest parent that has one."""
        while True:
            mark = self.marks.get(at) or self.marks.get(self._written(at))
            if mark is not None or not at:
                return mark
            at = at[:-1]

    def where(self, at: tuple = ()) -> str:
        """``file:line`` of the value at ``at`` (or of its closest parent that has a line)."""
        mark = self.mark(at)
        return f"{self.path}:{mark.line}" if mark else self.path

    def text(self, at: tuple, value: Any) -> str:
        """A scalar as the user typed it: ``007`` stays ``007``, ``1.50`` stays ``1.50``."""
        mark = self.marks.get(at) or self.marks.get(self._written(at))
        if mark and mark.text is not None:
            return mark.text
        return str(value)


def read_yaml(text: str, path: str) -> Document:
    """The one YAML document in ``text`` (``value`` None when it is empty), or a LayoutError."""
    composer = _Composer(path)
    handlers = composer.handlers()
    try:
        for event in yaml.parse(text, Loader=_Parser):
            handler = handlers.get(type(event))
            if handler is not None:
                handler(event)
    except yaml.YAMLError as exc:
        raise LayoutError(syntax_message(exc, text, path)) from None
    except RecursionError:  # not expected: parsing is iterative; kept so that no input gives a traceback
        raise LayoutError(f"{path}: the YAML is nested too deeply") from None
    return Document(composer.result, path, dict(composer.marks), composer.aliases)


# ----------------------------------------------------------------------------------------------
# Building values from events


@dataclass
class _Open:
    """A collection whose end event has not come yet."""

    value: list | dict
    at: tuple
    anchor: str | None
    first_mark: int  # index of this collection's own mark in the marks list
    total_before: int  # values counted before this collection began
    levels: int = 1  # collection levels in it, itself included, aliases expanded
    key: str | None = None  # a mapping waiting for the value of this key
    key_line: int = 0
    keys: dict[str, int] = field(default_factory=dict)  # key -> its line


@dataclass
class _Anchor:
    value: Any
    at: tuple
    mark: Mark
    size: int  # values, aliases expanded
    levels: int  # collection levels (0 for a scalar)


class _Composer:
    def __init__(self, path: str):
        self.path = path
        self.stack: list[_Open] = []
        self.marks: list[tuple[tuple, Mark]] = []
        self.aliases: dict[tuple, tuple] = {}
        self.anchors: dict[str, _Anchor | None] = {}  # None: still open (an alias to it recurses)
        self.total = 0
        self.documents = 0
        self.result: Any = None

    def fail(self, event, message: str) -> NoReturn:
        raise LayoutError(f"{self.path}:{event.start_mark.line + 1}: {message}")

    def handlers(self) -> dict[type, Callable]:
        """Event type -> what to do with it (a dict lookup per event: reading is event-bound)."""
        return {
            yaml.ScalarEvent: self._scalar,
            yaml.SequenceStartEvent: self._start,
            yaml.MappingStartEvent: self._start,
            yaml.SequenceEndEvent: self._end,
            yaml.MappingEndEvent: self._end,
            yaml.AliasEvent: self._alias,
            yaml.DocumentStartEvent: self._document,
        }

    def _document(self, event) -> None:
        self.documents += 1
        if self.documents > 1:
            self.fail(event, "the file holds more than one YAML document ('---'); a layout is one document")

    def _too_many(self, event) -> NoReturn:
        self.fail(
            event,
            f"the YAML holds more than {MAX_VALUES:,} values (an alias counts as often as it is used); a layout that large is refused",
        )

    def _count(self, event, size: int, levels: int) -> None:
        """Count ``size`` more values, nested ``levels`` collections below the open ones."""
        self.total += size
        if self.total > MAX_VALUES:
            self._too_many(event)
        if len(self.stack) + levels > MAX_DEPTH:
            self.fail(event, f"the YAML is nested more than {MAX_DEPTH} levels deep; a layout needs at most 4")
        if self.stack and levels:
            self.stack[-1].levels = max(self.stack[-1].levels, levels + 1)

    def _place(self, event, value: Any, line: int, text: str | None) -> tuple | None:
        """Put a finished value where it belongs; return its path (None when it is a mapping key)."""
        if not self.stack:
            self.result = value
            return ()
        parent = self.stack[-1]
        if isinstance(parent.value, list):
            parent.value.append(value)
            return parent.at + (len(parent.value) - 1,)
        if parent.key is None:  # this value is a key
            if text is None:
                self.fail(event, "a key must be a plain name, not a list or a mapping")
            if text in parent.keys:
                self.fail(event, f"key {shown(text)} is given twice (first on line {parent.keys[text]})")
            parent.keys[text] = line
            parent.key, parent.key_line = text, line
            return None
        at = parent.at + (parent.key,)
        parent.value[parent.key] = value
        parent.key = None
        return at

    def _scalar(self, event) -> None:
        self.total += 1
        if self.total > MAX_VALUES:
            self._too_many(event)
        style = event.style or None
        text = event.value
        value = _resolve(text) if event.tag is None and style is None else _construct(event, style, self)
        parent = self.stack[-1] if self.stack else None
        key_line = parent.key_line if parent is not None and parent.key is not None else 0
        line = event.start_mark.line + 1
        mark = Mark(line + (style == "|" or style == ">"), event.start_mark.column + 1, text, style, event.end_mark.line + 1, key_line)
        at = self._place(event, value, mark.line, text)
        if at is not None:
            self.marks.append((at, mark))
        if event.anchor is not None:
            self.anchors[event.anchor] = _Anchor(value, at or (), mark, 1, 0)

    def _alias(self, event) -> None:
        if event.anchor not in self.anchors:
            self.fail(event, f"alias *{event.anchor} names no anchor (&{event.anchor} must come before it)")
        anchor = self.anchors[event.anchor]
        if anchor is None:
            self.fail(event, f"alias *{event.anchor} is inside the value it names (a recursive alias)")
        self._count(event, anchor.size, anchor.levels)
        is_collection = isinstance(anchor.value, (list, dict))
        first = anchor.mark
        key_of = self.stack[-1].key_line if self.stack and isinstance(self.stack[-1].value, dict) else None
        at = self._place(event, anchor.value, event.start_mark.line + 1, None if is_collection else first.text)
        if at is None:
            return
        # The aliased values keep the lines where they were written (Document._written finds them).
        self.aliases[at] = anchor.at
        line = key_of if is_collection and key_of is not None else event.start_mark.line + 1
        self.marks.append((at, first._replace(line=line, column=event.start_mark.column + 1)))

    def _start(self, event) -> None:
        self._count(event, 1, 1)
        _check_collection_tag(event, self)
        value: list | dict = [] if isinstance(event, yaml.SequenceStartEvent) else {}
        parent = self.stack[-1] if self.stack else None
        line = event.start_mark.line + 1
        if parent is not None and isinstance(parent.value, dict):
            if parent.key is None:
                self.fail(event, "a key must be a plain name, not a list or a mapping")
            line = parent.key_line  # a block collection starts on the line after its key
        at = self._place(event, value, line, None)
        assert at is not None  # _place returns None only for a key, and a collection key failed above
        self.marks.append((at, Mark(line, event.start_mark.column + 1, None, None, line)))
        if event.anchor is not None:
            self.anchors[event.anchor] = None
        self.stack.append(_Open(value, at, event.anchor, len(self.marks) - 1, self.total - 1))

    def _end(self, event=None) -> None:
        frame = self.stack.pop()
        if self.stack:
            self.stack[-1].levels = max(self.stack[-1].levels, frame.levels + 1)
        if frame.anchor is not None:
            self.anchors[frame.anchor] = _Anchor(
                frame.value, frame.at, self.marks[frame.first_mark][1], self.total - frame.total_before, frame.levels
            )


# ----------------------------------------------------------------------------------------------
# Scalars

_NULL = {"", "~", "null", "Null", "NULL"}
_TRUE = {"true", "True", "TRUE", "yes", "Yes", "YES", "on", "On", "ON"}
_FALSE = {"false", "False", "FALSE", "no", "No", "NO", "off", "Off", "OFF"}
_DIGITS = r"[0-9](?:_?[0-9])*"
_INT = re.compile(rf"[-+]?{_DIGITS}")
_BASED_INT = re.compile(r"[-+]?0(?:x[0-9a-fA-F](?:_?[0-9a-fA-F])*|o[0-7](?:_?[0-7])*|b[01](?:_?[01])*)")
_FLOAT = re.compile(rf"[-+]?(?:{_DIGITS}(?:\.(?:{_DIGITS})?)?|\.{_DIGITS})(?:[eE][-+]?{_DIGITS})?")
_SPECIAL_FLOAT = re.compile(r"[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)")
_TIMESTAMP = re.compile(
    r"[0-9]{4}-[0-9]{1,2}-[0-9]{1,2}(?:(?:[Tt]|[ \t]+)[0-9]{1,2}:[0-9]{2}:[0-9]{2}(?:\.[0-9]*)?"
    r"(?:[ \t]*(?:Z|[-+][0-9]{1,2}(?::[0-9]{2})?))?)?"
)
_NUMBER_START = set("0123456789+-.")
_WORDS: dict[str, Any] = {**dict.fromkeys(_NULL), **dict.fromkeys(_TRUE, True), **dict.fromkeys(_FALSE, False)}
_LONGEST_INT = 400  # digits; longer ones are far outside a float's range anyway (and int() has a cap)


def _number(text: str) -> int | float | None:
    """The number ``text`` stands for, or None when it is not a number."""
    if _INT.fullmatch(text):
        digits = text.replace("_", "")
        if len(digits) > _LONGEST_INT:
            return float(digits)  # inf: refused as out of range where a number is expected
        return int(digits)
    if _BASED_INT.fullmatch(text):
        sign = -1 if text.startswith("-") else 1
        body = text.lstrip("+-").replace("_", "")
        return sign * int(body[2:], {"x": 16, "o": 8, "b": 2}[body[1]])
    if _FLOAT.fullmatch(text):
        return float(text.replace("_", ""))  # 1e309 is inf: refused as out of range where it matters
    if _SPECIAL_FLOAT.fullmatch(text):
        return float(text.lower().replace(".", ""))
    return None


def _resolve(text: str) -> Any:
    """A plain (unquoted, untagged) scalar's value."""
    if text[:1] in _NUMBER_START:
        number = _number(text)
        return text if number is None else number
    return _WORDS.get(text, text)


def _short_tag(tag: str) -> str:
    return "!!" + tag[len(_STANDARD) :] if tag.startswith(_STANDARD) else tag


def _construct(event, style: str | None, composer: _Composer) -> Any:
    tag, text = event.tag, event.value
    if tag is None or tag == "!":
        return _resolve(text) if style is None and tag is None else text
    kind = tag[len(_STANDARD) :] if tag.startswith(_STANDARD) else None
    bad = None
    if kind == "str":
        return text
    if kind == "null":
        if text in _NULL:
            return None
        bad = "is not null (~)"
    elif kind == "bool":
        if text in _TRUE or text in _FALSE:
            return text in _TRUE
        bad = "is not true or false"
    elif kind == "int":
        value = _number(text)
        if isinstance(value, int) or (isinstance(value, float) and _INT.fullmatch(text)):
            return value
        bad = "is not a whole number"
    elif kind == "float":
        value = _number(text)
        if value is not None:
            return float(value) if not isinstance(value, float) else value
        bad = "is not a number"
    elif kind == "timestamp":
        if _TIMESTAMP.fullmatch(text):
            return text  # nothing in a layout is a date: keep the text
        bad = "is not a date or time"
    else:
        composer.fail(event, f"unknown YAML tag {shown(_short_tag(tag))} (a layout holds plain names, numbers, lists and mappings)")
    composer.fail(event, f"{shown(text)} tagged {_short_tag(tag)} {bad}")


def _check_collection_tag(event, composer: _Composer) -> None:
    tag = event.tag
    expected = "seq" if isinstance(event, yaml.SequenceStartEvent) else "map"
    if tag is None or tag == "!" or tag == _STANDARD + expected:
        return
    composer.fail(event, f"unknown YAML tag {shown(_short_tag(tag))} (a layout holds plain names, numbers, lists and mappings)")


# ----------------------------------------------------------------------------------------------
# Syntax errors: where the mistake is, the line quoted with a caret, and a hint

_QUOTE_WIDTH = 76
_LINE_BREAK = re.compile("\r\n|[\r\n\x85\u2028\u2029]")  # what YAML counts as the end of a line


def syntax_message(exc: yaml.YAMLError, text: str, path: str) -> str:
    """``file:line:column: not valid YAML: ...`` then the line quoted with a caret under the column."""
    if isinstance(exc, yaml.reader.ReaderError) and isinstance(exc.character, int):
        return _character_message(chr(exc.character), text, path)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    context = getattr(exc, "context", None) or ""
    mark = getattr(exc, "problem_mark", None)
    context_mark = getattr(exc, "context_mark", None)
    if mark is None:
        return f"{path}: not valid YAML: {problem}"
    if "nesting depth" in problem:  # libyaml's own limit (1,000 levels), met while scanning ahead
        return f"{path}:{mark.line + 1}: the YAML is nested more than {MAX_DEPTH} levels deep; a layout needs at most 4"
    lines = _LINE_BREAK.split(text)  # as YAML counts lines, so that its marks index this list
    lines += [""] * (max(mark.line, context_mark.line if context_mark else 0) + 1 - len(lines))
    line, column = mark.line, mark.column  # 0-based here
    message = problem
    at_line = lines[line]
    if at_line[column : column + 1] == "\t" or "'\\t'" in problem:
        message = "a tab: indent with spaces (YAML does not allow tabs for indentation)"
    elif "could not find expected ':'" in problem and context_mark is not None:
        line = context_mark.line
        column = _after_first_word(lines[line], context_mark.column)
        message = f"a ':' is missing after {shown(lines[line][context_mark.column : column])}"
    elif "mapping values are not allowed" in problem:
        start = _plain_scalar_start(lines, line)
        if start < line:
            line = start
            indent = len(lines[line]) - len(lines[line].lstrip(" "))
            column = _after_first_word(lines[line], indent)
            message = f"a ':' is missing after {shown(lines[line][indent:column])}"
        else:
            message = "a ':' inside a value: put the value in quotes, or is a line break missing?"
    elif "expected ',' or ']'" in problem or "expected ',' or '}'" in problem:
        closing = "]" if "]" in problem else "}"
        if context_mark is not None and line > context_mark.line:
            line = _last_content_line(lines, line)
            column = len(lines[line].rstrip())
            message = (
                f"the '{'[' if closing == ']' else '{'}' opened on line {context_mark.line + 1} is not closed: "
                f"is a '{closing}' missing at the end of this line?"
            )
        else:
            message = f"expected ',' or '{closing}' here"
    elif "while scanning a quoted scalar" in context and context_mark is not None:
        line, column = context_mark.line, context_mark.column
        message = "this quote is never closed"
    elif context.startswith("while parsing a block") and context_mark is not None:
        message = f"this line is not indented like the lines above it (the block that starts on line {context_mark.line + 1})"
    return f"{path}:{line + 1}:{column + 1}: not valid YAML: {message}\n" + _quote(lines[line], column)


def _character_message(char: str, text: str, path: str) -> str:
    """A character YAML does not allow anywhere (a control character, for example)."""
    before = _LINE_BREAK.split(text[: max(text.find(char), 0)])
    line, column = len(before) - 1, len(before[-1])
    return (
        f"{path}:{line + 1}:{column + 1}: not valid YAML: the character U+{ord(char):04X} is not allowed in YAML "
        f"(a control character?); remove it\n" + _quote(_LINE_BREAK.split(text)[line], column)
    )


def _after_first_word(text: str, start: int) -> int:
    """Where a ':' would go after the key that starts at ``start``: after its first word."""
    end = start
    while end < len(text) and not text[end].isspace():
        end += 1
    return end


def _plain_scalar_start(lines: list[str], line: int) -> int:
    """The line where the plain scalar that runs into ``line`` starts (scalars fold over lines)."""
    start = line
    while start > 0:
        above = lines[start - 1].strip()
        if not above or above.startswith("#") or above.endswith(":") or ": " in above or above.startswith("- ") or above == "-":
            break
        start -= 1
    return start


def _last_content_line(lines: list[str], line: int) -> int:
    previous = line - 1
    while previous > 0 and (not lines[previous].strip() or lines[previous].lstrip().startswith("#")):
        previous -= 1
    return max(previous, 0)


def _quote(text: str, column: int) -> str:
    """The line (a window of it, when long) and a caret under ``column``."""
    text = text.rstrip("\r")
    start = 0
    if len(text) > _QUOTE_WIDTH:
        start = max(0, min(column - _QUOTE_WIDTH // 2, len(text) - _QUOTE_WIDTH))
        text = text[start : start + _QUOTE_WIDTH]
    shown_text = "".join(ch if ch.isprintable() else " " for ch in text)
    return f"    {shown_text}\n    {' ' * (column - start)}^"
