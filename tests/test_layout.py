"""The YAML layout loader: what a valid layout becomes, and the exact error for each mistake."""

from __future__ import annotations

import pytest
from helpers import GUITAR

from qroute.errors import LayoutError, UnknownLocationError
from qroute.layouts.layout import load_layout


def moves_of(layout) -> set[tuple[str, str]]:
    """The layout's directed moves as (from, to) name pairs, read from its CSR arrays."""
    names = layout.names
    return {(names[s], names[int(layout.targets[m])]) for s in range(layout.size) for m in layout.moves_from(s)}


# ----------------------------------------------------------------------------------------------
# Valid layouts


def test_guitar_layout_locations_moves_and_priority():
    layout = load_layout(GUITAR)
    assert layout.names == tuple(f"L{i}" for i in range(1, 10))
    assert layout.name == "guitar-factory"
    assert layout.move_count == 16
    assert len(layout.targets) == 16
    pairs = {frozenset(m) for m in moves_of(layout)}
    assert pairs == {
        frozenset(p)
        for p in [("L1", "L2"), ("L2", "L3"), ("L2", "L5"), ("L3", "L6"), ("L4", "L7"), ("L5", "L8"), ("L7", "L8"), ("L8", "L9")]
    }
    # every pair is two-way: 8 pairs, 16 directed moves
    assert all((b, a) in moves_of(layout) for a, b in moves_of(layout))
    assert layout.names[layout.top_priority] == "L6"
    assert layout.index("L6") == 5


def test_guitar_has_no_wall_crossing_moves():
    moves = moves_of(load_layout(GUITAR))
    for blocked in [("L1", "L4"), ("L4", "L5"), ("L5", "L6"), ("L6", "L9"), ("L1", "L1")]:
        assert blocked not in moves
        assert blocked[::-1] not in moves


def test_pair_listed_both_ways_gives_two_moves(write_layout):
    path = write_layout("""
        locations: [A, B, C]
        adjacency:
          A: [B]
          B: [A, C]
          C: [B]
    """)
    layout = load_layout(path)
    assert layout.move_count == 4
    assert moves_of(layout) == {("A", "B"), ("B", "A"), ("B", "C"), ("C", "B")}


def test_one_way_adds_one_direction_only(write_layout):
    path = write_layout("""
        locations: [A, B, C]
        adjacency:
          A: [B]
        one_way:
          B: [C]
          C: [A]
    """)
    layout = load_layout(path)
    assert moves_of(layout) == {("A", "B"), ("B", "A"), ("B", "C"), ("C", "A")}
    assert layout.move_count == 4


def test_one_way_duplicating_a_two_way_move_is_not_doubled(write_layout):
    path = write_layout("""
        locations: [A, B]
        adjacency:
          A: [B]
        one_way:
          B: [A]
    """)
    layout = load_layout(path)
    assert moves_of(layout) == {("A", "B"), ("B", "A")}
    assert layout.move_count == 2


def test_numeric_names_keep_their_text(write_layout):
    path = write_layout("""
        locations: [1, 2, 3]
        adjacency:
          1: [2]
          2: [3]
        priorities:
          3: 5
    """)
    layout = load_layout(path)
    assert layout.names == ("1", "2", "3")
    assert moves_of(layout) == {("1", "2"), ("2", "1"), ("2", "3"), ("3", "2")}
    assert layout.names[layout.top_priority] == "3"
    assert layout.index("2") == 1
    assert layout.index(2) == 1


def test_leading_zeros_and_decimals_keep_their_text(write_layout):
    path = write_layout("""
        locations: [007, 7, 1.50]
        adjacency:
          007: [7]
          1.50: [007]
        priorities:
          007: 10
    """)
    layout = load_layout(path)
    assert layout.names == ("007", "7", "1.50")
    assert moves_of(layout) == {("007", "7"), ("7", "007"), ("1.50", "007"), ("007", "1.50")}
    assert layout.names[layout.top_priority] == "007"
    assert layout.index("007") == 0
    assert layout.index("7") == 1


def test_disconnected_layout_loads(write_layout):
    path = write_layout("""
        locations: [A, B, C, D]
        adjacency:
          A: [B]
          C: [D]
    """)
    layout = load_layout(path)
    assert layout.size == 4
    assert moves_of(layout) == {("A", "B"), ("B", "A"), ("C", "D"), ("D", "C")}


def test_location_without_moves_loads(write_layout):
    path = write_layout("""
        locations: [A, B, LONELY]
        adjacency:
          A: [B]
    """)
    layout = load_layout(path)
    assert layout.size == 3
    assert list(layout.moves_from(layout.index("LONELY"))) == []


def test_highest_priority_wins_first_listed_on_tie(write_layout):
    path = write_layout("""
        locations: [A, B, C]
        adjacency:
          A: [B, C]
        priorities:
          B: 5
          C: 7
          A: 7
    """)
    assert load_layout(path).names[load_layout(path).top_priority] == "C"


def test_unknown_location_suggests_close_name():
    layout = load_layout(GUITAR)
    with pytest.raises(UnknownLocationError) as err:
        layout.index("L99")
    assert str(err.value) == "unknown location 'L99' in layout 'guitar-factory'; did you mean L9?"


# ----------------------------------------------------------------------------------------------
# Errors: each with its exact message and file:line


ERRORS = {
    "yaml-syntax": (
        """
        locations: [L1, L2
        adjacency:
          L1: [L2]
        """,
        "{path}:1:19: not valid YAML: the '[' opened on line 1 is not closed: is a ']' missing at the end of this line?\n"
        "    locations: [L1, L2\n"
        "                      ^",
    ),
    "not-a-mapping": (
        """
        - L1
        - L2
        """,
        "{path}:1: the layout must be a mapping of keys such as 'locations' and 'adjacency'",
    ),
    "scalar-document": (
        """
        just some words
        """,
        "{path}:1: the layout must be a mapping of keys such as 'locations' and 'adjacency'",
    ),
    "empty-document": (
        """
        # nothing but a comment
        """,
        "{path}: the layout is empty",
    ),
    "missing-locations": (
        """
        name: nowhere
        adjacency:
          L1: [L2]
        """,
        "{path}: 'locations' is missing: list the location names",
    ),
    "empty-locations": (
        """
        name: nowhere
        locations: []
        """,
        "{path}:2: 'locations' is empty",
    ),
    "locations-not-a-list": (
        """
        locations: L1
        """,
        "{path}:1: 'locations' must be a list of names",
    ),
    "duplicate-name": (
        """
        locations:
          - L1
          - L2
          - L1
        """,
        "{path}:4: location 'L1' is listed twice",
    ),
    "duplicate-name-written-differently": (
        """
        locations: ['007', 007]
        """,
        "{path}:1: location '007' is listed twice",
    ),
    "unknown-neighbour": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [L2, L3]
        """,
        "{path}:3: 'adjacency' of 'L1' names unknown location 'L3'",
    ),
    "unknown-adjacency-origin": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [L2]
          L5: [L1]
        """,
        "{path}:4: 'adjacency' names unknown location 'L5'",
    ),
    "unknown-one-way-target": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [L2]
        one_way:
          L2: [L9]
        """,
        "{path}:5: 'one_way' of 'L2' names unknown location 'L9'",
    ),
    "unknown-one-way-origin": (
        """
        locations: [L1, L2]
        one_way:
          L3: [L1]
        """,
        "{path}:3: 'one_way' names unknown location 'L3'",
    ),
    "unknown-priority": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [L2]
        priorities:
          L7: 5
        """,
        "{path}:5: a priority names unknown location 'L7'",
    ),
    "neighbours-not-a-list": (
        """
        locations: [L1, L2]
        adjacency:
          L1: L2
        """,
        "{path}:3: the neighbours of 'L1' must be a list of names (or a mapping of name to distance), got 'L2'",
    ),
    "priority-not-a-number": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [L2]
        priorities:
          L1: high
        """,
        "{path}:5: the priority of 'L1' must be a number, got 'high'",
    ),
    "priority-boolean": (
        """
        locations: [L1, L2]
        priorities:
          L1: yes
        """,
        "{path}:3: the priority of 'L1' must be a number, got 'yes'",
    ),
    "priority-infinite": (
        """
        locations: [L1, L2]
        priorities:
          L1: .inf
        """,
        "{path}:3: the priority of 'L1' must be a finite number, got '.inf'",
    ),
    "move-to-itself": (
        """
        locations: [L1, L2]
        adjacency:
          L2: [L1]
          L1: [L1]
        """,
        "{path}:4: 'L1' lists a move to itself; a robot that stays put is not a move",
    ),
    "one-way-to-itself": (
        """
        locations: [L1, L2]
        one_way:
          L2: [L2]
        """,
        "{path}:3: 'L2' lists a move to itself; a robot that stays put is not a move",
    ),
    "unknown-top-level-key": (
        """
        locations: [L1, L2]
        adjacenct:
          L1: [L2]
        """,
        "{path}:2: 'adjacenct' is not a layout key; did you mean 'adjacency'?",
    ),
    "duplicate-top-level-key": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [L2]
        adjacency:
          L2: [L1]
        """,
        "{path}:4: key 'adjacency' is given twice (first on line 2)",
    ),
    "duplicate-nested-key": (
        """
        locations: [L1, L2, L3]
        adjacency:
          L1: [L2]
          L2: [L3]
          L1: [L3]
        """,
        "{path}:5: key 'L1' is given twice (first on line 3)",
    ),
    "empty-neighbour": (
        """
        locations: [L1, L2]
        adjacency:
          L1: [~]
        """,
        "{path}:3: a neighbour of 'L1' must be a name, got nothing",
    ),
    "empty-adjacency": (
        """
        locations: [L1, L2]
        adjacency:
        """,
        "{path}:2: 'adjacency' is empty; leave it out or list moves",
    ),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_layout_error_message_and_line(case, write_layout):
    text, expected = ERRORS[case]
    path = write_layout(text, name=f"{case}.yaml")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == expected.format(path=path)


def test_missing_layout_file(tmp_path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}: no such layout file"


def test_layout_file_that_is_not_utf8(tmp_path):
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"locations: [\xff\xfe]\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}: not a text file (it is not UTF-8)"


def test_error_line_counts_leading_comment_lines(write_layout):
    path = write_layout("""
        # a comment
        # another comment

        locations: [A, B]
        adjacency:
          A: [B, Z]
    """)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}:6: 'adjacency' of 'A' names unknown location 'Z'"


def test_layout_name_defaults_to_file_stem(write_layout):
    path = write_layout(
        """
        locations: [A, B]
        adjacency:
          A: [B]
    """,
        name="aisle-7.yaml",
    )
    assert load_layout(path).name == "aisle-7"


def test_numeric_layout_name_keeps_its_text(write_layout):
    path = write_layout("""
        name: 0042
        locations: [A, B]
        adjacency: {A: [B]}
    """)
    assert load_layout(path).name == "0042"


def test_layout_with_distances_is_weighted(write_layout):
    path = write_layout("""
        locations: [A, B, C]
        adjacency:
          A: {B: 2.5}
        one_way:
          B: {C: 1}
    """)
    layout = load_layout(path)
    assert layout.weighted
    by_move = {
        (layout.names[s], layout.names[int(layout.targets[m])]): float(layout.distances[m])
        for s in range(layout.size)
        for m in layout.moves_from(s)
    }
    assert by_move == {("A", "B"): 2.5, ("B", "A"): 2.5, ("B", "C"): 1.0}


def test_same_move_with_two_distances_is_an_error(write_layout):
    path = write_layout("""
        locations: [A, B]
        adjacency:
          A: {B: 2}
          B: {A: 3}
    """)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}:4: the move B -> A is given two distances, 2 and 3"


def test_grid_layout_moves_and_walls(write_layout):
    path = write_layout("""
        grid: |
          ..#
          .>.
    """)
    layout = load_layout(path)
    assert layout.names == ("r0c0", "r0c1", "r1c0", "r1c1", "r1c2")
    assert moves_of(layout) == {
        ("r0c0", "r0c1"),
        ("r0c1", "r0c0"),
        ("r0c0", "r1c0"),
        ("r1c0", "r0c0"),
        ("r0c1", "r1c1"),
        ("r1c0", "r1c1"),
        ("r1c2", "r1c1"),
        ("r1c1", "r1c2"),  # the only move out of the one-way cell r1c1 is east
    }


def test_grid_row_of_the_wrong_width_names_its_line(write_layout):
    path = write_layout("""
        name: g
        grid: |
          ....
          ...
    """)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}:4: grid row 1 has 3 cells, row 0 has 4: every row must be as wide"
