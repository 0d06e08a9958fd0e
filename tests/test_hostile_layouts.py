"""Hostile layouts (issue 7, sections 2 and 4): each reproducer is refused with one exact
``error: file:line: ...`` line and exit 2, and the model trained before stays byte for byte.
Also: numbers as people write them, explicit tags, bounded reading (size cap, FIFOs), big grids
refused before any allocation proportional to them, and mutated shipped layouts never crash.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from helpers import GUITAR, LAYOUTS, ROOT, assert_clean_error
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qroute.layouts.layout
import qroute.layouts.yamlfile
from qroute.errors import LayoutError, QrouteError
from qroute.layouts.layout import build_layout, load_layout, parse_layout_yaml

GRAPH = "locations: [A, B]\nadjacency: {A: [B]}\n"
BIG = "9" * 401
SHOWN_BIG = f"'{BIG[:60]}' (cut; 401 characters)"


@pytest.fixture
def trained_before(run, model_path) -> bytes:
    """A model trained before the hostile layout, whose bytes must survive its refusal."""
    result = run(["train", GUITAR])
    assert result.exit_code == 0, result.stderr
    return model_path.read_bytes()


def assert_refused_keeping_model(run, path: Path, expected: str, model_path: Path, before: bytes) -> None:
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == expected
    assert_clean_error(run(["train", path]), 2, expected)
    assert model_path.read_bytes() == before
    assert sorted(p.name for p in model_path.parent.iterdir() if p.name.startswith(("model", ".model"))) == ["model.npz"]


def bomb(levels: int) -> str:
    """The classic alias bomb: each level a list of nine aliases of the level below."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "\n".join(lines + [f"locations: *a{levels - 1}"]) + "\n"


HOSTILE = {
    "recursive-alias": ("locations: &a [*a]\n", "{path}:1: alias *a is inside the value it names (a recursive alias)"),
    "nested-2000-flow": (
        "locations: " + "[" * 2000 + "]" * 2000 + "\n",
        "{path}:1: the YAML is nested more than 32 levels deep; a layout needs at most 4",
    ),
    "nested-2000-block": (
        "".join("  " * i + "-\n" for i in range(2000)),
        "{path}:33: the YAML is nested more than 32 levels deep; a layout needs at most 4",
    ),
    "401-digit-priority": (
        GRAPH + f"priorities: {{A: {BIG}}}\n",
        f"{{path}}:3: the priority of 'A' is out of range: {SHOWN_BIG} is beyond the largest number (about 1.8e308)",
    ),
    "401-digit-slip": (
        GRAPH + f"slip: {BIG}\n",
        f"{{path}}:3: slip is out of range: {SHOWN_BIG} is beyond the largest number (about 1.8e308)",
    ),
    "401-digit-distance": (
        f"locations: [A, B]\nadjacency:\n  A: {{B: {BIG}}}\n",
        f"{{path}}:3: the distance from 'A' to 'B' is out of range: {SHOWN_BIG} is beyond the largest number (about 1.8e308)",
    ),
    "1e309-distance": (
        "locations: [A, B]\nadjacency:\n  A: {B: 1e309}\n",
        "{path}:3: the distance from 'A' to 'B' is out of range: '1e309' is beyond the largest number (about 1.8e308)",
    ),
    "-1e309-priority": (
        GRAPH + "priorities:\n  B: -1e309\n",
        "{path}:4: the priority of 'B' is out of range: '-1e309' is beyond the largest number (about 1.8e308)",
    ),
    "tag-int": (GRAPH + "priorities: {A: !!int 'abc'}\n", "{path}:3: 'abc' tagged !!int is not a whole number"),
    "tag-float": (GRAPH + "priorities: {A: !!float .5.5}\n", "{path}:3: '.5.5' tagged !!float is not a number"),
    "tag-timestamp": (GRAPH + "name: !!timestamp 'garbage'\n", "{path}:3: 'garbage' tagged !!timestamp is not a date or time"),
    "tag-bool": (GRAPH + "slip: !!bool maybe\n", "{path}:3: 'maybe' tagged !!bool is not true or false"),
    "tag-local": (
        "locations: [A, !foo bar]\nadjacency: {A: [bar]}\n",
        "{path}:1: unknown YAML tag '!foo' (a layout holds plain names, numbers, lists and mappings)",
    ),
    "tag-python": (
        "locations: [A, !!python/name:os.system '']\n",
        "{path}:1: unknown YAML tag '!!python/name:os.system' (a layout holds plain names, numbers, lists and mappings)",
    ),
    "tag-python-object": (
        "!!python/object/apply:os.system ['true']\n",
        "{path}:1: unknown YAML tag '!!python/object/apply:os.system' (a layout holds plain names, numbers, lists and mappings)",
    ),
    "alias-bomb-9": (
        bomb(9),
        "{path}:7: the YAML holds more than 2,000,000 values (an alias counts as often as it is used); a layout that large is refused",
    ),
    "undefined-alias": ("locations: [A, *b]\n", "{path}:1: alias *b names no anchor (&b must come before it)"),
    "two-documents": (GRAPH + "---\n" + GRAPH, "{path}:3: the file holds more than one YAML document ('---'); a layout is one document"),
    "same-cell-twice-in-priorities": (
        "grid: |\n  ....\nstations:\n  Packing: [0, 3]\npriorities: {Packing: 999, r0c3: 5}\n",
        "{path}:5: a priority names 'r0c3', the same cell as 'Packing', which has a priority already; give each location one priority",
    ),
    "two-stations-on-one-cell": (
        "grid: |\n  ....\nstations:\n  Dock: [0, 3]\n  Pack: [0, 3]\n",
        "{path}:5: station 'Pack' at [0, 3] is on the cell of station 'Dock'; a cell has one name",
    ),
}


def test_the_alias_bomb_is_458_bytes():
    assert len(bomb(9).encode()) < 500  # the size of the campaign's reproducer: tiny text, 387 million values


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_layout_is_refused_and_the_model_stays(case, run, write_layout, model_path, trained_before):
    text, expected = HOSTILE[case]
    path = write_layout(text, name=f"{case}.yaml")
    assert_refused_keeping_model(run, path, expected.format(path=path), model_path, trained_before)


@pytest.mark.parametrize(
    "case",
    [
        "recursive-alias",
        "nested-2000-flow",
        "nested-2000-block",
        "401-digit-priority",
        "tag-int",
        "alias-bomb-9",
        "same-cell-twice-in-priorities",
    ],
)
def test_hostile_layout_without_libyaml_gives_the_same_message(case, write_layout, monkeypatch):
    """PyYAML's pure-Python parser (used where libyaml is missing) gives the same refusals."""
    monkeypatch.setattr(qroute.layouts.yamlfile, "_Parser", yaml.SafeLoader)
    text, expected = HOSTILE[case]
    path = write_layout(text, name=f"{case}.yaml")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == expected.format(path=path)


def test_alias_bomb_refused_within_bounded_memory(tmp_path):
    """Under a 1 GB address-space limit (the bomb took 3.1 GB at 7 levels and a MemoryError at 9)."""
    path = tmp_path / "bomb.yaml"
    path.write_text(bomb(9) + "adjacency:\n  x: [y]\n")
    code = textwrap.dedent(f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
        from qroute.errors import LayoutError
        from qroute.layouts.layout import load_layout
        try:
            load_layout({str(path)!r})
        except LayoutError as exc:
            print(exc)
    """)
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120, env=dict(os.environ, PYTHONPATH=str(ROOT))
    )
    assert proc.returncode == 0, proc.stderr
    assert (
        proc.stdout
        == f"{path}:7: the YAML holds more than 2,000,000 values (an alias counts as often as it is used); a layout that large is refused\n"
    )


def test_aliases_that_stay_small_are_read_with_their_lines(write_layout):
    path = write_layout("""
        locations: [A, B, C, D]
        adjacency:
          A: &hub [B, C]
          D: *hub
        priorities:
          B: &p 5
          C: *p
    """)
    layout = load_layout(path)
    names = layout.names
    assert {(names[s], names[int(layout.targets[m])]) for s in range(layout.size) for m in layout.moves_from(s)} == {
        ("A", "B"),
        ("B", "A"),
        ("A", "C"),
        ("C", "A"),
        ("D", "B"),
        ("B", "D"),
        ("D", "C"),
        ("C", "D"),
    }
    assert layout.priorities == {1: 5.0, 2: 5.0}
    bad = write_layout("locations: [A, B]\nadjacency:\n  A: &n [B, Z]\n  B: *n\n", name="bad.yaml")
    with pytest.raises(LayoutError) as err:
        load_layout(bad)
    assert str(err.value) == f"{bad}:3: 'adjacency' of 'A' names unknown location 'Z'"


# ----------------------------------------------------------------------------------------------
# Numbers as people write them


@pytest.mark.parametrize(
    "written, value",
    [
        ("1e3", 1000.0),
        ("1.0e3", 1000.0),
        ("1_000", 1000.0),
        ("1E3", 1000.0),
        ("2.5e-1", 0.25),
        (".5", 0.5),
        ("010", 10.0),
        ("0x1f", 31.0),
        ("0o17", 15.0),
        ("+7", 7.0),
        ("1_000.5", 1000.5),
        ("1e308", 1e308),
    ],
)
def test_distances_as_people_write_them(written, value, write_layout):
    layout = load_layout(write_layout(f"locations: [A, B]\nadjacency:\n  A: {{B: {written}}}\n"))
    assert layout.distances.tolist() == [value, value]
    assert layout.spec["adjacency"]["A"]["B"] == value


@pytest.mark.parametrize("written", ["1e3", "1_000", "1.0e3"])
def test_priorities_and_slip_as_people_write_them(written, write_layout):
    layout = load_layout(write_layout(GRAPH + f"priorities: {{A: {written}}}\nslip: 1e-1\n"))
    assert layout.priorities == {0: 1000.0}
    assert layout.slip == 0.1


@pytest.mark.parametrize(
    "written, message",
    [
        ("'5'", "the priority of 'A' must be a number, got '5'"),
        ("1__000", "the priority of 'A' must be a number, got '1__000'"),
        ("1e", "the priority of 'A' must be a number, got '1e'"),
        (".nan", "the priority of 'A' must be a finite number, got '.nan'"),
        ("-.inf", "the priority of 'A' must be a finite number, got '-.inf'"),
        ("!!str 5", "the priority of 'A' must be a number, got '5'"),
    ],
)
def test_what_is_not_a_usable_number(written, message, write_layout):
    path = write_layout(GRAPH + f"priorities:\n  A: {written}\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}:4: {message}"


@pytest.mark.parametrize("written, value", [("!!int '5'", 5.0), ("!!float 2", 2.0), ("!!int 1_000", 1000.0)])
def test_valid_explicit_tags_are_read(written, value, write_layout):
    assert load_layout(write_layout(GRAPH + f"priorities:\n  A: {written}\n")).priorities == {0: value}


def test_names_typed_as_numbers_or_dates_keep_their_text(write_layout):
    layout = load_layout(write_layout("locations: [1e3, 1_000, 2024-01-31, 0x1f, yes]\nadjacency: {1e3: [1_000, 2024-01-31, 0x1f, yes]}\n"))
    assert layout.names == ("1e3", "1_000", "2024-01-31", "0x1f", "yes")


# ----------------------------------------------------------------------------------------------
# Bounded reading


def test_fifo_as_a_layout_is_refused_without_blocking(run, tmp_path, model_path, trained_before):
    fifo = tmp_path / "layout.yaml"
    os.mkfifo(fifo)
    assert_refused_keeping_model(run, fifo, f"{fifo}: is not a regular file (it is a FIFO); give a layout file", model_path, trained_before)


def test_fifo_as_a_map_named_by_a_layout_is_refused(tmp_path, write_layout):
    os.mkfifo(tmp_path / "floor.map")
    path = write_layout("map: floor.map\n")
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{tmp_path / 'floor.map'}: is not a regular file (it is a FIFO); give a map file"


def test_socket_as_a_layout_is_refused(tmp_path):
    import socket

    path = tmp_path / "layout.yaml"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        with pytest.raises(LayoutError) as err:
            load_layout(path)
    assert str(err.value) == f"{path}: is not a regular file (it is a socket); give a layout file"


def test_directory_as_a_layout(tmp_path):
    with pytest.raises(LayoutError) as err:
        load_layout(tmp_path)
    assert str(err.value) == f"{tmp_path}: is a directory, not a layout file"


def test_layout_above_the_size_cap_is_refused_unread(tmp_path, monkeypatch):
    path = tmp_path / "huge.yaml"
    with open(path, "wb") as f:  # a sparse file: 65 MiB long, nothing written
        f.truncate(65 << 20)
    read = []
    monkeypatch.setattr(os, "fdopen", lambda *a, **k: read.append(a) or pytest.fail("the file was opened for reading"))
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}: the layout file is 65 MiB, more than the 64 MiB qroute reads"
    assert qroute.layouts.layout.MAX_LAYOUT_BYTES == 64 << 20


def test_a_file_that_grows_past_the_cap_is_cut(tmp_path, monkeypatch):
    """A file whose size grew after it was checked (or that lies about it) is read only up to the cap."""
    path = tmp_path / "growing.yaml"
    path.write_text(GRAPH + "#" * 100 + "\n")
    monkeypatch.setattr(qroute.layouts.layout, "MAX_LAYOUT_BYTES", 64)
    real_fstat = os.fstat
    monkeypatch.setattr(os, "fstat", lambda fd: os.stat_result(real_fstat(fd)[:6] + (10,) + real_fstat(fd)[7:]))
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}: the layout file is more than the 64 bytes qroute reads"


def test_a_7000_by_7000_grid_is_refused_before_it_is_built(tmp_path, write_layout):
    """49 million cells: refused by count (it hit a MemoryError at 13.7 GB), under a 1.5 GB limit."""
    yaml_path = tmp_path / "giant.yaml"
    with open(yaml_path, "w") as f:
        f.write("grid: |\n")
        row = "  " + "." * 7000 + "\n"
        for _ in range(7000):
            f.write(row)
    map_path = tmp_path / "giant.map"
    with open(map_path, "w") as f:
        f.write("type octile\nheight 7000\nwidth 7000\nmap\n")
        row = "." * 7000 + "\n"
        for _ in range(7000):
            f.write(row)
    code = textwrap.dedent(f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (3 << 29, 3 << 29))
        from qroute.errors import LayoutError
        from qroute.layouts.layout import load_layout
        for path in ({str(yaml_path)!r}, {str(map_path)!r}):
            try:
                load_layout(path)
            except LayoutError as exc:
                print(exc)
    """)
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300, env=dict(os.environ, PYTHONPATH=str(ROOT))
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == (
        f"{yaml_path}:2: the grid has 7,000 x 7,000 = 49,000,000 cells, more than the 16,777,216 qroute reads\n"
        f"{map_path}:2: the map has 7,000 x 7,000 = 49,000,000 cells, more than the 16,777,216 qroute reads\n"
    )


def test_check_size_sees_the_size_before_the_build(write_layout, monkeypatch):
    """The hook a memory check uses: it runs with the exact size, before the grid is built."""
    seen = []

    def refuse(size):
        seen.append((size.locations, size.moves, size.size, size.move_count))
        raise LayoutError("too big for this test")

    monkeypatch.setattr(qroute.layouts.layout, "build_grid", lambda *a: pytest.fail("built before the size check"))
    with pytest.raises(LayoutError, match="too big for this test"):
        load_layout(LAYOUTS / "large-warehouse.yaml", check_size=refuse)
    monkeypatch.undo()
    layout = load_layout(LAYOUTS / "large-warehouse.yaml")
    assert seen == [(layout.size, layout.move_count, layout.size, layout.move_count)] == [(3410, 12114, 3410, 12114)]


@pytest.mark.parametrize("name", ["guitar.yaml", "small-warehouse.yaml", "large-warehouse.yaml", "cross-dock.map"])
def test_estimate_matches_the_built_layout(name):
    spec, where = qroute.layouts.layout.read_spec(LAYOUTS / name)
    size = qroute.layouts.layout.estimate(spec, where)
    layout = build_layout(spec)
    assert size.locations == layout.size
    assert size.moves >= layout.move_count
    if layout.grid is not None:
        assert size.moves == layout.move_count  # exact for grids


# ----------------------------------------------------------------------------------------------
# Mutated shipped layouts: a clean refusal or a layout, never a traceback

SEEDS = [p.read_text() for p in sorted(LAYOUTS.glob("*.yaml"))] + [
    "locations: [A, B, C]\nadjacency:\n  A: {B: 2.5, C: 1}\none_way:\n  C: [B]\npriorities: {A: 3}\nrewards: {scheme: auto}\nslip: 0.1\n",
    "grid: |\n  ..>.\n  .#v.\nstations:\n  D: [0, 0]\npriorities: {D: 4, r1c3: 2}\n",
]
PIECES = list("aAB019 .#@><^v:-[]{},&*!|'\"\n\t~_e+\r\x85\u2028\x00") + [
    "!!int ",
    "!!float ",
    "&a ",
    "*a",
    "\n  ",
    ": ",
    "- ",
    "1e3",
    "r0c0",
]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_mutated_layouts_are_refused_in_one_line_or_load(seed):
    rng = random.Random(seed)
    text = rng.choice(SEEDS)
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(text) + 1)
        if rng.random() < 0.5:
            text = text[:i] + rng.choice(PIECES) + text[i:]
        else:
            text = text[:i] + text[i + rng.randint(1, 6) :]
    try:
        layout = parse_layout_yaml(text, "mutated.yaml")
    except QrouteError as exc:
        message = str(exc)
        assert message.startswith("mutated.yaml")
        assert "\n" not in message or "not valid YAML" in message  # only syntax errors quote their line
        return
    rebuilt = build_layout(layout.spec)  # what a model load does
    assert rebuilt.content_hash == layout.content_hash
    assert rebuilt.names == layout.names and (rebuilt.targets == layout.targets).all()
