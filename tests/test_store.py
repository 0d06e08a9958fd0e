"""The model file format 2: a route reads only its goal; what the file holds; the streaming writer.

Hostile and damaged files are in test_store_hostile.py.
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from crafting import guitar_model, members, metadata_of, rewrite, saved  # noqa: F401 (guitar_model, saved: fixtures)
from helpers import LAYOUTS, assert_clean_error

from qroute.errors import ModelError, RouteError
from qroute.layouts.layout import load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.learning.training import train
from qroute.model.store import ModelFile, content_hash, peek_model
from qroute.model.store.reading import ModelFile as _ModelFile
from qroute.model.trained import open_model, save_model
from qroute.routing.routes import plan_route, plan_routes


@pytest.fixture(scope="module")
def warehouse_model():
    return train(plan_training(load_layout(LAYOUTS / "small-warehouse.yaml"), TrainingOptions()))


@pytest.fixture
def reads(monkeypatch) -> list[list[int]]:
    """Every call to read Q rows from a file, as the list of goal columns it read."""
    calls: list[list[int]] = []
    original = _ModelFile.read_rows

    def recording(self, columns):
        calls.append(sorted(np.asarray(columns).reshape(-1).tolist()))
        return original(self, columns)

    monkeypatch.setattr(_ModelFile, "read_rows", recording)
    return calls


def column_of(model, name: str) -> int:
    return model.column(model.layout.index(name))


# ----------------------------------------------------------------------------------------------
# A route reads only its goal


def test_a_goal_row_is_one_slice_of_the_file_at_its_offset(saved, guitar_model):
    with zipfile.ZipFile(saved) as archive:
        info = archive.getinfo("q.npy")
    data = saved.read_bytes()
    name_length, extra_length = (
        int.from_bytes(data[info.header_offset + 26 : info.header_offset + 28], "little"),
        int.from_bytes(data[info.header_offset + 28 : info.header_offset + 30], "little"),
    )
    start = info.header_offset + 30 + name_length + extra_length
    header = io.BytesIO(data[start : start + 128])
    np.lib.format.read_magic(header)
    np.lib.format.read_array_header_1_0(header)
    rows_at = start + header.tell()
    m = guitar_model.layout.move_count
    column = column_of(guitar_model, "L1")
    row = np.frombuffer(data[rows_at + column * m * 4 : rows_at + (column + 1) * m * 4], dtype="<f4")
    assert row.tobytes() == np.ascontiguousarray(guitar_model.q[:, column]).tobytes()


def test_route_reads_only_its_goal(run, trained_guitar, reads):
    model = open_model(trained_guitar)
    assert run(["route", "L9", "L1"]).stdout == "L9 → L8 → L5 → L2 → L1\n"
    assert reads == [[column_of(model, "L1")]]


def test_route_with_a_stop_reads_the_stop_and_the_goal(run, trained_guitar, reads):
    model = open_model(trained_guitar)
    assert run(["route", "L9", "L1", "--via", "L3"]).stdout == "L9 → L8 → L5 → L2 → L3 → L2 → L1\n"
    assert sorted(sum(reads, [])) == sorted([column_of(model, "L3"), column_of(model, "L1")])


@pytest.mark.parametrize(
    "args",
    [
        ["show-qtable", "--goal", "L3", "--format", "csv"],
        ["show-qtable", "--goal", "L3", "--format", "table"],
        ["show-policy", "--goal", "L3"],
        ["simulate", "L9", "L3", "--trips", "10"],
    ],
    ids=["show-qtable-csv", "show-qtable-table", "show-policy", "simulate"],
)
def test_one_goal_commands_read_one_goal(run, trained_guitar, reads, args):
    result = run(args)
    assert result.exit_code == 0, result.stderr
    assert reads == [[column_of(open_model(trained_guitar), "L3")]]


def test_show_rewards_reads_no_q_values(run, trained_guitar, reads):
    assert run(["show-rewards", "--goal", "L6", "--format", "csv"]).exit_code == 0
    assert reads == []


def test_pairs_read_only_the_goals_they_name(run, trained_guitar, reads):
    result = run(["route", "--pairs", "-"], input="L9\tL1\nL1\tL6\nL5\tL1\n")
    assert result.stdout == "L9 → L8 → L5 → L2 → L1\nL1 → L2 → L3 → L6\nL5 → L2 → L1\n"
    model = open_model(trained_guitar)
    assert reads == [sorted([column_of(model, "L1"), column_of(model, "L6")])]


def test_damage_in_another_goals_row_is_not_read_by_a_route_but_is_caught_by_check(run, saved, tmp_path):
    model = open_model(saved)
    column = column_of(model, "L3")
    q = members(saved)["q"].copy()
    q[column, 0] += 1.0  # as if a bit had rotted in goal L3's row
    path = rewrite(saved, tmp_path / "rotten.npz", q=q)
    assert run(["route", "L9", "L1", "--model", path]).stdout == "L9 → L8 → L5 → L2 → L1\n"
    message = f"{path}: the Q-values for goal 'L3' do not match their digest; the file was altered or damaged"
    assert_clean_error(run(["route", "L9", "L3", "--model", path]), 2, message)
    assert_clean_error(run(["check", "--model", path]), 2, message)
    assert_clean_error(run(["show-qtable", "--format", "csv", "--model", path]), 2, message)


def test_file_backed_model_gives_what_the_trained_model_holds(tmp_path, warehouse_model):
    path = tmp_path / "warehouse.npz"
    save_model(warehouse_model, path)
    lazy = open_model(path)
    for column in (0, 7, len(warehouse_model.goals) - 1):
        assert lazy.q_column(column).tobytes() == np.ascontiguousarray(warehouse_model.q[:, column]).tobytes()
        assert lazy.best_moves_for(column).tolist() == warehouse_model.best_moves[:, column].tolist()
        assert lazy.next_hops_for(column).tolist() == warehouse_model.next_hops[:, column].tolist()
    assert lazy.q_columns([5, 2, 5]).tobytes() == np.ascontiguousarray(warehouse_model.q[:, [5, 2, 5]]).tobytes()
    assert lazy.q.tobytes() == warehouse_model.q.tobytes()
    assert lazy.next_hops.tolist() == warehouse_model.next_hops.tolist()


def test_batch_routes_are_the_single_routes_for_every_pair(tmp_path, warehouse_model):
    path = tmp_path / "warehouse.npz"
    save_model(warehouse_model, path)
    lazy = open_model(path)
    n = lazy.layout.size
    pairs = [(s, g) for s in range(n) for g in range(n)]
    batch = plan_routes(lazy, pairs)
    for (s, g), found in zip(pairs, batch):
        single = plan_route(warehouse_model, s, g)
        assert (found.stops, found.distance) == (single.stops, single.distance)


def test_batch_routes_through_a_hub_and_a_dead_end_are_the_single_routes(write_layout):
    # A hub with 30 moves (slots few locations have, done apart) and a location with no way out.
    leaves = [f"A{i}" for i in range(1, 31)]
    layout = load_layout(
        write_layout(f"""
        locations: [H, {", ".join(leaves)}, D]
        adjacency: {{H: [{", ".join(leaves)}]}}
        one_way: {{A7: [D]}}
    """)
    )
    assert layout.move_table.sparse  # the hub's moves beyond the first are sparse slots
    model = train(plan_training(layout, TrainingOptions()))
    pairs = [(s, g) for s in range(layout.size) for g in range(layout.size)]
    refused = 0
    for (s, g), found in zip(pairs, plan_routes(model, pairs)):
        try:
            expected = plan_route(model, s, g)
        except RouteError as exc:  # from D nothing can be reached
            assert isinstance(found, RouteError) and str(found) == str(exc)
            refused += 1
            continue
        assert (found.stops, found.distance) == (expected.stops, expected.distance)
    assert refused == layout.size - 1


def test_batch_routes_add_up_distances_like_single_routes(write_layout, tmp_path):
    layout = load_layout(
        write_layout("""
        locations: [A, B, C, D]
        adjacency:
          A: {B: 1.5, C: 0.1}
          B: {D: 2.25}
          C: {D: 3.3}
    """)
    )
    model = train(plan_training(layout, TrainingOptions()))
    pairs = [(s, g) for s in range(4) for g in range(4)]
    for (s, g), found in zip(pairs, plan_routes(model, pairs)):
        assert found.distance == plan_route(model, s, g).distance
    assert plan_routes(model, [(0, 3)])[0].distance == 0.1 + 3.3


def test_peek_model_gives_the_metadata_cheaply_or_none(saved, tmp_path):
    meta = peek_model(saved)
    assert meta["format_version"] == 2 and meta["goal_count"] == 9 and meta["layout"]["name"] == "guitar-factory"
    (tmp_path / "text.txt").write_text("hello")
    os.mkfifo(tmp_path / "fifo")
    assert [peek_model(tmp_path / name) for name in ("text.txt", "fifo", "missing.npz")] == [None, None, None]


def test_content_hash_covers_metadata_goals_stay_values_and_digests(saved):
    arrays = members(saved)
    meta = metadata_of(arrays)
    base = content_hash(meta, arrays["goals"], arrays["q_stay"], arrays["digests"])
    assert base == meta["content_hash"]
    bumped_stay = arrays["q_stay"].copy()
    bumped_stay[0] += 1
    bumped_digests = arrays["digests"].copy()
    bumped_digests[4, 0] ^= 1
    changed_meta = dict(meta, written_at="2000-01-01T00:00:00+00:00")
    assert (
        len(
            {
                base,
                content_hash(changed_meta, arrays["goals"], arrays["q_stay"], arrays["digests"]),
                content_hash(meta, arrays["goals"][::-1].copy(), arrays["q_stay"], arrays["digests"]),
                content_hash(meta, arrays["goals"], bumped_stay, arrays["digests"]),
                content_hash(meta, arrays["goals"], arrays["q_stay"], bumped_digests),
            }
        )
        == 5
    )


def test_each_digest_is_the_sha256_of_its_row(saved):
    arrays = members(saved)
    for row, digest in zip(arrays["q"], arrays["digests"]):
        assert hashlib.sha256(np.ascontiguousarray(row).tobytes()).digest() == digest.tobytes()


def test_a_reader_keeps_reading_the_model_it_opened_when_it_is_replaced(run, trained_guitar, write_layout):
    reader = ModelFile(trained_guitar)
    other = write_layout("""
        locations: [A, B]
        adjacency: {A: [B]}
    """)
    assert run(["train", other]).exit_code == 0
    assert reader.layout.names[0] == "L1" and reader.read_all().shape == (9, 16)


# ----------------------------------------------------------------------------------------------
# The streaming writer (what a sharded training streams its goals into)


def stream(path: Path, model, pieces: list[int], layout=None):
    from qroute.model.store import ModelWriter, model_metadata

    meta = model_metadata(model.layout, model.rewards, model.slip, model.options, model.training)
    rows = np.ascontiguousarray(model.q.T)
    with ModelWriter(path, meta, model.goals, model.layout.move_count, layout=layout) as writer:
        first = 0
        for size in pieces:
            writer.write(rows[first : first + size], model.q_stay[first : first + size])
            first += size
    return path


def test_rows_streamed_in_uneven_pieces_make_the_same_model(tmp_path, warehouse_model):
    whole = tmp_path / "whole.npz"
    save_model(warehouse_model, whole)
    goals = len(warehouse_model.goals)
    pieces = stream(tmp_path / "pieces.npz", warehouse_model, [1, 0, 5, goals - 7, 1])  # no layout given: rebuilt from the spec
    a, b = members(whole), members(pieces)
    for name in ("q", "q_stay", "goals", "digests"):
        assert a[name].tobytes() == b[name].tobytes()
    assert open_model(pieces).q.tobytes() == warehouse_model.q.tobytes()


def test_a_writer_that_misses_goals_saves_nothing(tmp_path, saved, guitar_model):
    before = saved.read_bytes()
    with pytest.raises(ValueError, match="the writer got 8 of 9 goals' rows; nothing was saved"):
        stream(saved, guitar_model, [8])
    assert saved.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["guitar.npz", "home", "xdg-data"]


def test_a_failure_while_streaming_leaves_the_old_model_and_no_temporary_file(tmp_path, saved, guitar_model):
    from qroute.model.store import ModelWriter, model_metadata

    before = saved.read_bytes()
    meta = model_metadata(guitar_model.layout, guitar_model.rewards, guitar_model.slip, guitar_model.options, guitar_model.training)
    with pytest.raises(RuntimeError, match="a worker died"):
        with ModelWriter(saved, meta, guitar_model.goals, guitar_model.layout.move_count) as writer:
            writer.write(np.ascontiguousarray(guitar_model.q.T)[:4], guitar_model.q_stay[:4])
            raise RuntimeError("a worker died")
    assert saved.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["guitar.npz", "home", "xdg-data"]


def test_metadata_that_would_not_load_is_refused_before_any_row_is_written(tmp_path, guitar_model):
    from qroute.model.store import ModelWriter, model_metadata

    meta = model_metadata(guitar_model.layout, guitar_model.rewards, float("nan"), guitar_model.options, guitar_model.training)
    path = tmp_path / "nan.npz"
    with pytest.raises(ModelError) as err:
        ModelWriter(path, meta, guitar_model.goals, guitar_model.layout.move_count)
    assert str(err.value) == f"{path}: not saved: its metadata would not load (slip is NaN)"
    assert not path.exists()
