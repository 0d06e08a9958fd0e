"""Layout mistakes explained where they are (issue 8, section 2): YAML syntax errors at the line and
column of the mistake with the line quoted and a caret under it, plain hints for the common ones,
"did you mean" for names and keys, and a layout with nothing to learn refused.
"""

from __future__ import annotations

import pytest
import yaml
from helpers import GUITAR, assert_clean_error

import qroute.layouts.yamlfile
from qroute.errors import LayoutError
from qroute.layouts.layout import load_layout

SYNTAX = {
    "missing-colon-in-block": (
        "locations: [A, B]\nadjacency:\n  A [B]\n  B: [A]\n",
        "{path}:3:4: not valid YAML: a ':' is missing after 'A'\n      A [B]\n       ^",
    ),
    "missing-colon-after-top-key": (
        "name: x\nlocations: [A, B]\nadjacency\n  A: [B]\n",
        "{path}:3:10: not valid YAML: a ':' is missing after 'adjacency'\n    adjacency\n             ^",
    ),
    "missing-colon-on-the-last-line": (
        "locations: [A, B, C]\nadjacency:\n  A: [B]\n  B [C]\n",
        "{path}:4:4: not valid YAML: a ':' is missing after 'B'\n      B [C]\n       ^",
    ),
    "missing-colon-on-the-last-line-without-newline": (
        "locations: [A, B, C]\nadjacency:\n  A: [B]\n  B [C]",
        "{path}:4:4: not valid YAML: a ':' is missing after 'B'\n      B [C]\n       ^",
    ),
    "tab-indent": (
        "locations: [A, B]\nadjacency:\n\tA: [B]\n",
        "{path}:3:1: not valid YAML: a tab: indent with spaces (YAML does not allow tabs for indentation)\n     A: [B]\n    ^",
    ),
    "unclosed-list": (
        "locations: [L1, L2\nadjacency:\n  L1: [L2]\n",
        "{path}:1:19: not valid YAML: the '[' opened on line 1 is not closed: is a ']' missing at the end of this line?\n"
        "    locations: [L1, L2\n                      ^",
    ),
    "unclosed-mapping": (
        "locations: [A, B]\nadjacency: {A: [B]\nslip: 0\n",
        "{path}:2:19: not valid YAML: the '{{' opened on line 2 is not closed: is a '}}' missing at the end of this line?\n"
        "    adjacency: {{A: [B]\n                      ^",
    ),
    "unclosed-quote": (
        "name: 'abc\nlocations: [A]\n",
        "{path}:1:7: not valid YAML: this quote is never closed\n    name: 'abc\n          ^",
    ),
    "colon-inside-a-value": (
        "name: a: b\nlocations: [A]\n",
        "{path}:1:8: not valid YAML: a ':' inside a value: put the value in quotes, or is a line break missing?\n    name: a: b\n           ^",
    ),
    "indented-too-far": (
        "locations: [A, B]\nadjacency:\n  A: [B]\n   B: [A]\n",
        "{path}:4:4: not valid YAML: this line is not indented like the lines above it (the block that starts on line 3)\n"
        "       B: [A]\n       ^",
    ),
}


@pytest.mark.parametrize("parser", ["libyaml", "python"])
@pytest.mark.parametrize("case", list(SYNTAX))
def test_yaml_syntax_error_at_its_line_and_column(case, parser, write_layout, monkeypatch):
    if parser == "python":
        monkeypatch.setattr(qroute.layouts.yamlfile, "_Parser", yaml.SafeLoader)
    elif not hasattr(yaml, "CSafeLoader"):
        pytest.skip("PyYAML without libyaml")
    text, expected = SYNTAX[case]
    path = write_layout(text, name=f"{case}.yaml")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == expected.format(path=path)


def test_syntax_error_through_the_cli_keeps_the_model(run, write_layout, model_path):
    assert run(["train", GUITAR]).exit_code == 0
    before = model_path.read_bytes()
    path = write_layout("locations: [A, B]\nadjacency:\n  A [B]\n  B: [A]\n")
    result = run(["train", path])
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr == f"error: {path}:3:4: not valid YAML: a ':' is missing after 'A'\n      A [B]\n       ^\n"
    assert model_path.read_bytes() == before


def test_a_long_line_is_quoted_around_the_mistake(write_layout):
    names = ", ".join(f"L{i}" for i in range(2000))
    path = write_layout(f"locations: [{names}\nadjacency:\n  L1: [L2]\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    first, quoted, caret = str(err.value).split("\n")
    assert first.startswith(f"{path}:1:{len('locations: [') + len(names) + 1}: not valid YAML: the '[' opened on line 1")
    assert len(quoted) == 4 + 76 and quoted.endswith("L1998, L1999")
    assert caret == " " * (len(quoted)) + "^"


def test_control_characters_in_the_quoted_line_are_not_echoed(write_layout):
    path = write_layout("name: 'a\x1b[31mb\nlocations: [A]\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert "\x1b" not in str(err.value)
    assert str(err.value) == (
        f"{path}:1:9: not valid YAML: the character U+001B is not allowed in YAML (a control character?); "
        "remove it\n    name: 'a [31mb\n            ^"
    )


# ----------------------------------------------------------------------------------------------
# A grid without '|'


@pytest.mark.parametrize(
    "text, line",
    [
        ("grid:\n  ....\n  .##.\n  ....\n", 2),  # folded into '.... .##. ....'
        ("grid:\n  ....\n  #...\n", 2),  # a row starting with '#' read as a comment
        ("grid:\n  ....\n", 2),  # even one row: below its key, only 'grid: |' keeps rows apart
        ("grid: >\n  ....\n  .##.\n", 2),
        ("grid: '....\n  .##.'\n", 1),
    ],
)
def test_grid_without_a_bar_is_explained(text, line, write_layout):
    path = write_layout(text)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == (
        f"{path}:{line}: without '|' after 'grid:', YAML folds the rows into one line; "
        "write 'grid: |' so that each row stays a line of its own"
    )


def test_one_row_grid_on_its_key_line_is_fine(write_layout):
    assert load_layout(write_layout("grid: ...\n")).grid.rows == ("...",)


# ----------------------------------------------------------------------------------------------
# Did you mean

NAMES = {
    "adjacency-target": (
        "locations: [AisleA, AisleB, Dock]\nadjacency:\n  AisleA: [Aisleb]\n",
        "{path}:3: 'adjacency' of 'AisleA' names unknown location 'Aisleb'; did you mean 'AisleB'?",
    ),
    "adjacency-origin": (
        "locations: [AisleA, AisleB, Dock]\nadjacency:\n  Dok: [AisleB]\n",
        "{path}:3: 'adjacency' names unknown location 'Dok'; did you mean 'Dock'?",
    ),
    "one-way-target-with-distance": (
        "locations: [AisleA, AisleB, Dock]\none_way:\n  Dock: {Aisle_A: 2}\n",
        "{path}:3: 'one_way' of 'Dock' names unknown location 'Aisle_A'; did you mean 'AisleA'?",
    ),
    "priority": (
        "locations: [AisleA, AisleB, Dock]\nadjacency: {AisleA: [AisleB]}\npriorities:\n  dock: 5\n",
        "{path}:4: a priority names unknown location 'dock'; did you mean 'Dock'?",
    ),
    "priority-nothing-close": (
        "locations: [AisleA, AisleB, Dock]\nadjacency: {AisleA: [AisleB]}\npriorities:\n  Shipping: 5\n",
        "{path}:4: a priority names unknown location 'Shipping'",
    ),
    "grid-priority-station": (
        "grid: |\n  ...\nstations:\n  Packing: [0, 2]\npriorities:\n  Pakcing: 5\n",
        "{path}:6: a priority names unknown location 'Pakcing'; did you mean 'Packing'?",
    ),
    "grid-priority-blocked": (
        "grid: |\n  .#.\n  ...\npriorities:\n  r0c1: 5\n",
        "{path}:5: a priority names 'r0c1', a cell that is blocked (shelving)",
    ),
    "grid-priority-outside": (
        "grid: |\n  ...\n  ...\npriorities:\n  r9c40: 5\n",
        "{path}:5: a priority names 'r9c40', a cell that is outside the 2 x 3 grid",
    ),
    "key-station": (
        "grid: |\n  ...\nstation:\n  Dock: [0, 0]\n",
        "{path}:3: 'station' is not a layout key; did you mean 'stations'?",
    ),
    "key-adjacent": (
        "locations: [A, B]\nadjacent:\n  A: [B]\n",
        "{path}:2: 'adjacent' is not a layout key; did you mean 'adjacency'?",
    ),
    "key-priority": (
        "locations: [A, B]\nadjacency: {A: [B]}\npriority: {A: 1}\n",
        "{path}:3: 'priority' is not a layout key; did you mean 'priorities'?",
    ),
    "key-nothing-close": (
        "locations: [A, B]\nadjacency: {A: [B]}\nfloorplan: x\n",
        "{path}:3: 'floorplan' is not a layout key (known keys: adjacency, locations, name, one_way, positions, priorities, rewards, slip)",
    ),
    "reward-key": (
        "locations: [A, B]\nadjacency: {A: [B]}\nrewards:\n  goals: 5\n",
        "{path}:4: 'goals' is not a reward key; did you mean 'goal'?",
    ),
    "reward-scheme": (
        "locations: [A, B]\nadjacency: {A: [B]}\nrewards:\n  scheme: living_penalty\n",
        "{path}:4: reward scheme must be one of auto, destination-bonus, living-penalty, got 'living_penalty'; did you mean 'living-penalty'?",
    ),
}


@pytest.mark.parametrize("case", list(NAMES))
def test_unknown_names_and_keys_suggest_the_close_one(case, run, write_layout, model_path):
    text, expected = NAMES[case]
    path = write_layout(text)
    message = expected.format(path=path)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == message
    assert_clean_error(run(["train", path]), 2, message)
    assert not model_path.exists()


# ----------------------------------------------------------------------------------------------
# Nothing to learn


@pytest.mark.parametrize(
    "text, message",
    [
        ("locations: [A]\n", "{path}: no location has a move to another ('adjacency' and 'one_way' list none): there is nothing to learn"),
        (
            "locations: [A, B, C]\nadjacency:\n  A: []\n",
            "{path}: no location has a move to another ('adjacency' and 'one_way' list none): there is nothing to learn",
        ),
        ("grid: |\n  .\n", "{path}:2: no floor cell of the grid has a floor neighbour to move to: there is nothing to learn"),
        (
            "name: g\ngrid: |\n  .#.\n  #.#\n",
            "{path}:3: no floor cell of the grid has a floor neighbour to move to: there is nothing to learn",
        ),
        ("grid: |\n  <>\n", "{path}:2: no floor cell of the grid has a floor neighbour to move to: there is nothing to learn"),
    ],
)
def test_a_layout_without_moves_is_refused_and_the_model_stays(text, message, run, write_layout, model_path):
    assert run(["train", GUITAR]).exit_code == 0
    before = model_path.read_bytes()
    path = write_layout(text)
    assert_clean_error(run(["train", path]), 2, message.format(path=path))
    assert model_path.read_bytes() == before


def test_a_layout_with_one_move_is_enough(write_layout):
    layout = load_layout(write_layout("locations: [A, B]\none_way: {A: [B]}\n"))
    assert layout.move_count == 1


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "locations: [A, B]\nadjacency: {A: [B]}\npositions: {A: [0, 0], Bb: [1, 1]}\n",
            "{path}:3: 'positions' names unknown location 'Bb'; did you mean 'B'?",
        ),
        ("locations: [A, B]\nadjacency: {A: [B]}\npositions: {A: [0, x]}\n", "{path}:3: the y of 'A' must be a number, got 'x'"),
        ("locations: [A, B]\nadjacency: {A: [B]}\npositions: {A: [0]}\n", "{path}:3: the position of 'A' must be [x, y], two numbers"),
        ("locations: [A, B]\nadjacency: {A: [B]}\npositions: [A]\n", "{path}:3: 'positions' must map locations to [x, y]"),
    ],
)
def test_positions_of_a_graph_layout_are_checked(run, write_layout, model_path, text, message):
    from helpers import assert_layout_refused

    path = write_layout(text)
    assert_layout_refused(run, path, message.format(path=path), model_path)


def test_positions_are_kept_in_the_spec(write_layout):
    from qroute.layouts.layout import load_layout

    layout = load_layout(write_layout("locations: [A, B]\nadjacency: {A: [B]}\npositions: {A: [0, 0.5], B: [1e3, 2]}\n"))
    assert layout.spec["positions"] == {"A": [0.0, 0.5], "B": [1000.0, 2.0]}
