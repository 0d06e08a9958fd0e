"""The model file format 2: a route reads only its goal, and no file, however made, ends in a traceback.

Crafted files are built here from a real model: a forger who knows the format can recompute every
digest and hash (``resealed``), so each check behind the hashes is reached and tested too.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qroute.errors import ModelError, RouteError
from qroute.layout import load_layout
from qroute.learning import TrainingOptions, plan_training, train
from qroute.model import load_model, open_model, save_model
from qroute.routes import plan_route, plan_routes
from qroute.store import ModelFile, content_hash, peek_model
from qroute.store.reading import ModelFile as _ModelFile

from conftest import GUITAR, LAYOUTS, assert_clean_error
from crafting import encoded, members, metadata_of, npy_bytes, resealed, rewrite, write_members, write_zip


@pytest.fixture(scope="module")
def guitar_model():
    return train(plan_training(load_layout(GUITAR), TrainingOptions()))


@pytest.fixture(scope="module")
def warehouse_model():
    return train(plan_training(load_layout(LAYOUTS / "small-warehouse.yaml"), TrainingOptions()))


@pytest.fixture
def saved(tmp_path, guitar_model) -> Path:
    path = tmp_path / "guitar.npz"
    save_model(guitar_model, path)
    return path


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
    name_length, extra_length = int.from_bytes(data[info.header_offset + 26 : info.header_offset + 28], "little"), int.from_bytes(data[info.header_offset + 28 : info.header_offset + 30], "little")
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


@pytest.mark.parametrize("args", [
    ["show-qtable", "--goal", "L3", "--format", "csv"],
    ["show-qtable", "--goal", "L3", "--format", "table"],
    ["show-policy", "--goal", "L3"],
    ["simulate", "L9", "L3", "--trips", "10"],
], ids=["show-qtable-csv", "show-qtable-table", "show-policy", "simulate"])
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
    layout = load_layout(write_layout(f"""
        locations: [H, {', '.join(leaves)}, D]
        adjacency: {{H: [{', '.join(leaves)}]}}
        one_way: {{A7: [D]}}
    """))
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
    layout = load_layout(write_layout("""
        locations: [A, B, C, D]
        adjacency:
          A: {B: 1.5, C: 0.1}
          B: {D: 2.25}
          C: {D: 3.3}
    """))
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


# ----------------------------------------------------------------------------------------------
# Hostile files: each refused in one line, before anything big is read or allocated


def refused(path: Path, message: str) -> None:
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: {message}"


DAMAGED = "not a qroute model file, or a damaged one"
ALTERED = "the file was altered or damaged"


def test_plain_npy_is_refused(tmp_path):
    path = tmp_path / "array.npz"
    np.save(path.with_suffix(".npy"), np.zeros((3, 3)))
    path.with_suffix(".npy").rename(path)
    refused(path, "not a qroute model file (it is a single numpy .npy array, not a model archive)")


def test_compressed_members_are_refused_before_any_inflating(saved, tmp_path):
    arrays = members(saved)
    path = tmp_path / "deflated.npz"
    np.savez_compressed(path, **arrays)
    refused(path, f"{DAMAGED} (member 'q.npy' is compressed)")


def test_a_deflate_bomb_is_refused_without_inflating_it(tmp_path):
    bomb = npy_bytes(np.zeros(100_000_000, dtype=np.uint8))  # 100 MB of zeros, about 100 KB deflated
    path = write_zip(tmp_path / "bomb.npz", {"metadata.npy": bomb}, compression=zipfile.ZIP_DEFLATED)
    assert path.stat().st_size < 1_000_000
    refused(path, f"{DAMAGED} (member 'metadata.npy' is compressed)")


def test_member_claiming_a_huge_shape_is_refused_before_reading(saved, tmp_path):
    path = _with_member(saved, tmp_path, "q", _npy_claiming((10**10, 10**9), "<f4", payload=16))
    refused(path, f"{DAMAGED} (member 'q.npy' claims shape (10000000000, 1000000000) but holds 16 bytes)")


def _npy_claiming(shape, descr: str, payload: int) -> bytes:
    """A .npy header claiming ``shape`` of ``descr`` values, followed by ``payload`` bytes."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": descr, "fortran_order": False, "shape": shape})
    return buffer.getvalue() + bytes(payload)


def _with_member(saved: Path, tmp_path: Path, name: str, data: bytes) -> Path:
    entries = {f"{k}.npy": npy_bytes(v) for k, v in members(saved).items()}
    entries[f"{name}.npy"] = data
    return write_zip(tmp_path / f"crafted-{name}.npz", entries)


@pytest.mark.parametrize("shape, descr, payload, problem", [
    ((-1, 16), "<f4", 64, "member 'q.npy' claims an impossible shape (-1, 16)"),
    ((9, 16), "|O", 9 * 16 * 8, "member 'q.npy' holds object values in a layout qroute never writes"),
    ((2**62, 2**62), "<f4", 0, "member 'q.npy' claims shape (4611686018427387904, 4611686018427387904) but holds 0 bytes"),
], ids=["negative", "object", "overflowing"])
def test_members_with_impossible_headers_are_refused(saved, tmp_path, shape, descr, payload, problem):
    refused(_with_member(saved, tmp_path, "q", _npy_claiming(shape, descr, payload)), f"{DAMAGED} ({problem})")


def test_fortran_order_member_is_refused(saved, tmp_path):
    q = np.asfortranarray(members(saved)["q"])
    refused(_with_member(saved, tmp_path, "q", npy_bytes(q)), f"{DAMAGED} (member 'q.npy' holds float32 values in a layout qroute never writes)")


def test_garbage_npy_header_is_refused(saved, tmp_path):
    refused(_with_member(saved, tmp_path, "goals", b"\x93NUMPY\x01\x00\x10\x00{'descr': os.sy}\n"), f"{DAMAGED} (member 'goals.npy' is not a readable .npy array)")


@pytest.mark.parametrize("member, array", [
    ("goals", np.arange(9, dtype=np.float64)),
    ("goals", np.arange(9, dtype=np.int64).reshape(3, 3)),
    ("q", np.zeros((9, 16), dtype=">f4")),
    ("q_stay", np.zeros(8, dtype=np.float32)),
    ("digests", np.zeros((9, 31), dtype=np.uint8)),
], ids=["goals-float", "goals-2d", "q-big-endian", "q_stay-short", "digests-short"])
def test_members_of_the_wrong_dtype_or_shape_are_refused(saved, tmp_path, member, array):
    path = rewrite(saved, tmp_path / "wrong.npz", **{member: array})
    refused(path, f"the model's arrays do not fit together; {ALTERED}")


@pytest.mark.parametrize("goals, problem", [
    (np.array([0, 1, 2, 3, 4, 5, 6, 7, 9]), "out of range"),
    (np.array([0, 1, 2, 3, 4, 5, 6, 7, -1]), "negative"),
    (np.array([0, 1, 2, 3, 4, 5, 6, 7, 7]), "duplicated"),
], ids=["out-of-range", "negative", "duplicated"])
def test_goals_that_do_not_fit_the_layout_are_refused(saved, tmp_path, goals, problem):
    path = rewrite(saved, tmp_path / "goals.npz", reseal=True, goals=goals.astype(np.int64))
    refused(path, f"the model's Q-values do not fit its layout; {ALTERED}")


def test_a_model_without_goals_is_refused(saved, tmp_path):
    meta = metadata_of(members(saved))
    meta["goal_count"] = 0
    path = rewrite(saved, tmp_path / "empty.npz", reseal=True, meta=meta, goals=np.zeros(0, np.int64), q=np.zeros((0, 16), np.float32),
                   q_stay=np.zeros(0, np.float32), digests=np.zeros((0, 32), np.uint8))
    refused(path, f"the model's metadata is damaged (goal_count is 0); {ALTERED}")


def test_metadata_nested_100000_deep_is_refused(saved, tmp_path):
    deep = np.frombuffer(b"[" * 100_000 + b"]" * 100_000, dtype=np.uint8)
    refused(rewrite(saved, tmp_path / "deep.npz", metadata=deep), "the model's metadata is damaged (nested too deeply)")


def test_metadata_nested_100000_deep_inside_a_field_is_refused(saved, tmp_path):
    text = metadata_of(members(saved))
    raw = json.dumps(text).replace('"training": {', '"training": {"deep": ' + "[" * 100_000 + "]" * 100_000 + ", ")
    refused(rewrite(saved, tmp_path / "deep.npz", metadata=np.frombuffer(raw.encode(), np.uint8)), "the model's metadata is damaged (nested too deeply)")


@pytest.mark.parametrize("meta_json, message", [
    ("[1, 2, 3]", "not a qroute model file"),
    ('"qroute-model"', "not a qroute model file"),
    ("null", "not a qroute model file"),
    ('{"format": "qroute-model"}', "model format version None is not supported by qroute 0.2.0 (it reads version 2); train the model again"),
], ids=["list", "string", "null", "no-version"])
def test_metadata_of_the_wrong_shape_is_refused(saved, tmp_path, meta_json, message):
    refused(rewrite(saved, tmp_path / "shape.npz", metadata=np.frombuffer(meta_json.encode(), np.uint8)), message)


FIELD_CASES = {
    "slip-nan": (("slip",), float("nan"), "slip is NaN"),
    "slip-text": (("slip",), "0.1", "slip is '0.1'"),
    "slip-one": (("slip",), 1.0, "slip is 1.0"),
    "slip-negative": (("slip",), -0.1, "slip is -0.1"),
    "slip-bool": (("slip",), True, "slip is true"),
    "gamma-text": (("rewards", "gamma"), "0.75", "rewards.gamma is '0.75'"),
    "gamma-big": (("rewards", "gamma"), 1.5, "rewards.gamma is 1.5"),
    "gamma-one-bonus": (("rewards", "gamma"), 1.0, "rewards.gamma is 1 with destination-bonus rewards, whose values it makes infinite"),
    "goal-infinite": (("rewards", "goal"), float("inf"), "rewards.goal is Infinity"),
    "scheme-unknown": (("rewards", "scheme"), "bonus", "rewards.scheme is 'bonus'"),
    "rewards-list": (("rewards",), [1, 2], "rewards is a JSON list"),
    "episodes-negative": (("training", "episodes"), -1, "training.episodes is -1"),
    "episodes-text": (("training", "episodes"), "many", "training.episodes is 'many'"),
    "history-list-of-numbers": (("training", "history"), [1, 2], "training.history is a JSON list"),
    "converged-text": (("training", "converged"), "yes", "training.converged is 'yes'"),
    "training-list": (("training",), [], "training is a JSON list"),
    "seed-text": (("options", "seed"), "x", "options.seed is 'x'"),
    "alpha-nan": (("options", "alpha"), float("nan"), "options.alpha is NaN"),
    "goals-numbers": (("options", "goals"), [1, 2], "options.goals is a JSON list"),
    "options-string": (("options",), "fast", "options is 'fast'"),
    "layout-list": (("layout",), [], "layout is a JSON list"),
    "version-number": (("qroute_version",), 2, "qroute_version is 2"),
    "hash-short": (("content_hash",), "abc", "content_hash is 'abc'"),
}


@pytest.mark.parametrize("case", FIELD_CASES.values(), ids=FIELD_CASES.keys())
def test_metadata_fields_of_the_wrong_type_or_range_are_refused(saved, tmp_path, case):
    keys, value, problem = case
    meta = metadata_of(members(saved))
    section = meta
    for key in keys[:-1]:
        section = section[key]
    section[keys[-1]] = value
    if keys == ("layout",):
        from qroute.layout import spec_hash
        meta["layout_hash"] = spec_hash(value)
    arrays = resealed(members(saved), meta)
    if keys == ("content_hash",):
        arrays["metadata"] = encoded(meta)  # a hash of the wrong form cannot match, so it is checked first
        problem = None
    path = write_members(tmp_path / "field.npz", arrays)
    if problem is None:
        refused(path, f"the model's contents do not match its content hash; {ALTERED}")
    else:
        refused(path, f"the model's metadata is damaged ({problem}); {ALTERED}")


def test_a_nan_slip_is_refused_before_check_can_spend_minutes_on_it(run, saved, tmp_path):
    meta = metadata_of(members(saved))
    meta["slip"] = float("nan")
    path = write_members(tmp_path / "nan-slip.npz", resealed(members(saved), meta))
    assert_clean_error(run(["check", "--model", path]), 2, f"{path}: the model's metadata is damaged (slip is NaN); {ALTERED}")


def test_missing_metadata_fields_are_refused(saved, tmp_path):
    meta = metadata_of(members(saved))
    del meta["slip"], meta["rewards"]
    refused(write_members(tmp_path / "lacking.npz", resealed(members(saved), meta)), f"the model's metadata is damaged (it lacks rewards, slip); {ALTERED}")


@pytest.mark.parametrize("spec", [{"grid": 5}, {"locations": ["A", "B"], "adjacency": {"A": ["B"]}}, {"locations": "ab"}, {"grid": ["..", "."]}],
                         ids=["grid-number", "adjacency-list", "locations-string", "ragged"])
def test_layout_specs_that_do_not_build_or_fit_are_refused(saved, tmp_path, spec):
    # How far a crafted spec gets depends on how strictly build_layout checks specs; it never gets
    # past the check that the layout fits the Q-values.
    from qroute.layout import spec_hash

    meta = metadata_of(members(saved))
    meta["layout"], meta["layout_hash"] = spec, spec_hash(spec)
    path = write_members(tmp_path / "spec.npz", resealed(members(saved), meta))
    with pytest.raises(ModelError) as err:
        load_model(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: the model's layout is damaged (") or message == f"{path}: the model's Q-values do not fit its layout; {ALTERED}"


def test_an_extra_member_is_refused(saved, tmp_path):
    refused(rewrite(saved, tmp_path / "extra.npz", payload=np.zeros(3)), f"the model file holds members qroute never writes (payload); it was altered or damaged")


def test_a_member_twice_is_refused(saved, tmp_path):
    entries = {f"{k}.npy": npy_bytes(v) for k, v in members(saved).items()}
    path = tmp_path / "twice.npz"
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
        with pytest.warns(UserWarning):
            archive.writestr("q.npy", entries["q.npy"])
    refused(path, f"{DAMAGED} (member 'q.npy' twice)")


def test_a_central_directory_pointing_at_another_member_is_refused(saved, tmp_path):
    data = bytearray(saved.read_bytes())
    with zipfile.ZipFile(saved) as archive:
        infos = {info.filename: info for info in archive.infolist()}
    # aim q_stay's directory entry at goals' local header (offsets sit in the ZIP64 extra field)
    old, new = infos["q_stay.npy"].header_offset.to_bytes(8, "little"), infos["goals.npy"].header_offset.to_bytes(8, "little")
    at = data.index(b"q_stay.npy", data.index(b"PK\x01\x02"))
    end = data.index(old, at)
    data[end : end + 8] = new
    path = tmp_path / "aimed.npz"
    path.write_bytes(bytes(data))
    refused(path, f"{DAMAGED} (member 'q_stay.npy' has a damaged local header)")


def test_a_model_of_format_1_asks_to_train_again(saved, tmp_path):
    arrays = members(saved)
    meta = metadata_of(arrays)
    v1 = {"format": "qroute-model", "format_version": 1, "qroute_version": "0.1.0", "layout": meta["layout"]}
    path = write_members(tmp_path / "old.npz", {"q": arrays["q"].T.copy(), "q_stay": arrays["q_stay"], "goals": arrays["goals"],
                                                "indptr": np.zeros(10, np.int64), "targets": np.zeros(16, np.int32), "metadata": encoded(v1)})
    refused(path, "this model was written by qroute 0.1.0 in model format 1, which qroute 0.2.0 does not read; train it again with 'qroute train LAYOUT'")


HOSTILE_FILES = ("random", "npy", "deflated", "nan-slip", "deep-json", "truncated", "format-1")


def _hostile(kind: str, saved: Path, tmp_path: Path) -> Path:
    path = tmp_path / f"{kind}.npz"
    arrays = members(saved)
    if kind == "random":
        path.write_bytes(np.random.default_rng(7).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    elif kind == "npy":
        np.save(tmp_path / "a.npy", arrays["q"])
        (tmp_path / "a.npy").rename(path)
    elif kind == "deflated":
        np.savez_compressed(path, **arrays)
    elif kind == "nan-slip":
        meta = metadata_of(arrays)
        meta["slip"] = float("nan")
        write_members(path, resealed(arrays, meta))
    elif kind == "deep-json":
        write_members(path, dict(arrays, metadata=np.frombuffer(b"{\"a\":" * 50_000 + b"1" + b"}" * 50_000, np.uint8)))
    elif kind == "truncated":
        path.write_bytes(saved.read_bytes()[:-200])
    elif kind == "format-1":
        write_members(path, dict(arrays, metadata=encoded({"format": "qroute-model", "format_version": 1})))
    return path


COMMANDS = {
    "route": ["route", "L9", "L1"], "pairs": ["route", "--pairs", "-"], "show-qtable": ["show-qtable", "--format", "csv"],
    "show-rewards": ["show-rewards", "--format", "csv"], "show-policy": ["show-policy", "--format", "csv"],
    "check": ["check"], "simulate": ["simulate", "L9", "L1", "--trips", "5"],
}


@pytest.mark.parametrize("command", COMMANDS.values(), ids=COMMANDS.keys())
@pytest.mark.parametrize("kind", HOSTILE_FILES)
def test_every_command_refuses_every_hostile_file_in_one_line(run, saved, tmp_path, kind, command):
    path = _hostile(kind, saved, tmp_path)
    result = run([*command, "--model", path], input="L9\tL1\n")
    assert_clean_error(result, 2, startswith=f"{path}: ")


# ----------------------------------------------------------------------------------------------
# Byte flips and truncations: refused, or harmless (zip timestamps, CRCs, attributes: nothing read)


def _load_or_refuse(path: Path, original) -> None:
    try:
        loaded = load_model(path)
    except ModelError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(f"{path}: ")
        return
    assert loaded.q.tobytes() == original.q.tobytes()
    assert loaded.q_stay.tobytes() == original.q_stay.tobytes()
    assert loaded.goals.tolist() == original.goals.tolist()
    assert (loaded.layout.spec, loaded.rewards, loaded.slip, loaded.options, loaded.training) == (
        original.layout.spec, original.rewards, original.slip, original.options, original.training)


def test_every_one_byte_flip_is_refused_or_harmless(saved, tmp_path):
    original = load_model(saved)
    data = saved.read_bytes()
    path = tmp_path / "flipped.npz"
    refused_count = 0
    for at in range(len(data)):
        path.write_bytes(data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :])
        try:
            load_model(path)
        except ModelError:
            refused_count += 1
        _load_or_refuse(path, original)
    # every byte of the arrays and the metadata is covered: only zip bookkeeping may change unseen
    assert refused_count > 0.9 * len(data)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(at=st.integers(min_value=0), value=st.integers(min_value=0, max_value=255))
def test_random_byte_changes_are_refused_or_harmless(saved, tmp_path, at, value):
    original = load_model(saved)
    data = bytearray(saved.read_bytes())
    data[at % len(data)] = value
    path = tmp_path / "changed.npz"
    path.write_bytes(bytes(data))
    _load_or_refuse(path, original)


def test_every_truncation_is_refused(saved, tmp_path):
    data = saved.read_bytes()
    path = tmp_path / "short.npz"
    for length in range(0, len(data), 7):
        path.write_bytes(data[:length])
        with pytest.raises(ModelError) as err:
            load_model(path)
        assert "\n" not in str(err.value)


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
    assert len({base,
                content_hash(changed_meta, arrays["goals"], arrays["q_stay"], arrays["digests"]),
                content_hash(meta, arrays["goals"][::-1].copy(), arrays["q_stay"], arrays["digests"]),
                content_hash(meta, arrays["goals"], bumped_stay, arrays["digests"]),
                content_hash(meta, arrays["goals"], arrays["q_stay"], bumped_digests)}) == 5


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


def test_an_unknown_compression_method_is_refused(saved, tmp_path):
    # qroute 0.1 let numpy open such a member: NotImplementedError, a traceback
    data = bytearray(saved.read_bytes())
    central = data.index(b"PK\x01\x02")
    data[central + 10 : central + 12] = (99).to_bytes(2, "little")  # q.npy's method in the central directory
    path = tmp_path / "method-99.npz"
    path.write_bytes(bytes(data))
    refused(path, f"{DAMAGED} (member 'q.npy' is compressed)")


# ----------------------------------------------------------------------------------------------
# The streaming writer (what a sharded training streams its goals into)


def stream(path: Path, model, pieces: list[int], layout=None):
    from qroute.store import ModelWriter, model_metadata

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
    from qroute.store import ModelWriter, model_metadata

    before = saved.read_bytes()
    meta = model_metadata(guitar_model.layout, guitar_model.rewards, guitar_model.slip, guitar_model.options, guitar_model.training)
    with pytest.raises(RuntimeError, match="a worker died"):
        with ModelWriter(saved, meta, guitar_model.goals, guitar_model.layout.move_count) as writer:
            writer.write(np.ascontiguousarray(guitar_model.q.T)[:4], guitar_model.q_stay[:4])
            raise RuntimeError("a worker died")
    assert saved.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["guitar.npz", "home", "xdg-data"]


def test_metadata_that_would_not_load_is_refused_before_any_row_is_written(tmp_path, guitar_model):
    from qroute.store import ModelWriter, model_metadata

    meta = model_metadata(guitar_model.layout, guitar_model.rewards, float("nan"), guitar_model.options, guitar_model.training)
    path = tmp_path / "nan.npz"
    with pytest.raises(ModelError) as err:
        ModelWriter(path, meta, guitar_model.goals, guitar_model.layout.move_count)
    assert str(err.value) == f"{path}: not saved: its metadata would not load (slip is NaN)"
    assert not path.exists()
