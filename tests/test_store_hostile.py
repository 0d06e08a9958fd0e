"""No model file, however made, ends in a traceback: crafted, damaged, flipped and truncated files.

Crafted files are built from a real model: a forger who knows the format can recompute every digest
and hash (``resealed``), so each check behind the hashes is reached and tested too. Each refusal is
one line, before anything big is read or allocated.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from crafting import encoded, guitar_model, members, metadata_of, npy_bytes, resealed, rewrite, saved, write_members, write_zip  # noqa: F401 (fixtures)
from helpers import assert_clean_error
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qroute.errors import ModelError
from qroute.model.trained import load_model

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


@pytest.mark.parametrize(
    "shape, descr, payload, problem",
    [
        ((-1, 16), "<f4", 64, "member 'q.npy' claims an impossible shape (-1, 16)"),
        ((9, 16), "|O", 9 * 16 * 8, "member 'q.npy' holds object values in a layout qroute never writes"),
        ((2**62, 2**62), "<f4", 0, "member 'q.npy' claims shape (4611686018427387904, 4611686018427387904) but holds 0 bytes"),
    ],
    ids=["negative", "object", "overflowing"],
)
def test_members_with_impossible_headers_are_refused(saved, tmp_path, shape, descr, payload, problem):
    refused(_with_member(saved, tmp_path, "q", _npy_claiming(shape, descr, payload)), f"{DAMAGED} ({problem})")


def test_fortran_order_member_is_refused(saved, tmp_path):
    q = np.asfortranarray(members(saved)["q"])
    refused(
        _with_member(saved, tmp_path, "q", npy_bytes(q)), f"{DAMAGED} (member 'q.npy' holds float32 values in a layout qroute never writes)"
    )


def test_garbage_npy_header_is_refused(saved, tmp_path):
    refused(
        _with_member(saved, tmp_path, "goals", b"\x93NUMPY\x01\x00\x10\x00{'descr': os.sy}\n"),
        f"{DAMAGED} (member 'goals.npy' is not a readable .npy array)",
    )


@pytest.mark.parametrize(
    "member, array",
    [
        ("goals", np.arange(9, dtype=np.float64)),
        ("goals", np.arange(9, dtype=np.int64).reshape(3, 3)),
        ("q", np.zeros((9, 16), dtype=">f4")),
        ("q_stay", np.zeros(8, dtype=np.float32)),
        ("digests", np.zeros((9, 31), dtype=np.uint8)),
    ],
    ids=["goals-float", "goals-2d", "q-big-endian", "q_stay-short", "digests-short"],
)
def test_members_of_the_wrong_dtype_or_shape_are_refused(saved, tmp_path, member, array):
    path = rewrite(saved, tmp_path / "wrong.npz", **{member: array})
    refused(path, f"the model's arrays do not fit together; {ALTERED}")


@pytest.mark.parametrize(
    "goals, problem",
    [
        (np.array([0, 1, 2, 3, 4, 5, 6, 7, 9]), "out of range"),
        (np.array([0, 1, 2, 3, 4, 5, 6, 7, -1]), "negative"),
        (np.array([0, 1, 2, 3, 4, 5, 6, 7, 7]), "duplicated"),
    ],
    ids=["out-of-range", "negative", "duplicated"],
)
def test_goals_that_do_not_fit_the_layout_are_refused(saved, tmp_path, goals, problem):
    path = rewrite(saved, tmp_path / "goals.npz", reseal=True, goals=goals.astype(np.int64))
    refused(path, f"the model's Q-values do not fit its layout; {ALTERED}")


def test_a_model_without_goals_is_refused(saved, tmp_path):
    meta = metadata_of(members(saved))
    meta["goal_count"] = 0
    path = rewrite(
        saved,
        tmp_path / "empty.npz",
        reseal=True,
        meta=meta,
        goals=np.zeros(0, np.int64),
        q=np.zeros((0, 16), np.float32),
        q_stay=np.zeros(0, np.float32),
        digests=np.zeros((0, 32), np.uint8),
    )
    refused(path, f"the model's metadata is damaged (goal_count is 0); {ALTERED}")


def test_metadata_nested_100000_deep_is_refused(saved, tmp_path):
    deep = np.frombuffer(b"[" * 100_000 + b"]" * 100_000, dtype=np.uint8)
    refused(rewrite(saved, tmp_path / "deep.npz", metadata=deep), "the model's metadata is damaged (nested too deeply)")


def test_metadata_nested_100000_deep_inside_a_field_is_refused(saved, tmp_path):
    text = metadata_of(members(saved))
    raw = json.dumps(text).replace('"training": {', '"training": {"deep": ' + "[" * 100_000 + "]" * 100_000 + ", ")
    refused(
        rewrite(saved, tmp_path / "deep.npz", metadata=np.frombuffer(raw.encode(), np.uint8)),
        "the model's metadata is damaged (nested too deeply)",
    )


@pytest.mark.parametrize(
    "meta_json, message",
    [
        ("[1, 2, 3]", "not a qroute model file"),
        ('"qroute-model"', "not a qroute model file"),
        ("null", "not a qroute model file"),
        (
            '{"format": "qroute-model"}',
            "model format version None is not supported by qroute 0.2.0 (it reads version 2); train the model again",
        ),
    ],
    ids=["list", "string", "null", "no-version"],
)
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
        from qroute.layouts.layout import spec_hash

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
    refused(
        write_members(tmp_path / "lacking.npz", resealed(members(saved), meta)),
        f"the model's metadata is damaged (it lacks rewards, slip); {ALTERED}",
    )


@pytest.mark.parametrize(
    "spec",
    [{"grid": 5}, {"locations": ["A", "B"], "adjacency": {"A": ["B"]}}, {"locations": "ab"}, {"grid": ["..", "."]}],
    ids=["grid-number", "adjacency-list", "locations-string", "ragged"],
)
def test_layout_specs_that_do_not_build_or_fit_are_refused(saved, tmp_path, spec):
    # How far a crafted spec gets depends on how strictly build_layout checks specs; it never gets
    # past the check that the layout fits the Q-values.
    from qroute.layouts.layout import spec_hash

    meta = metadata_of(members(saved))
    meta["layout"], meta["layout_hash"] = spec, spec_hash(spec)
    path = write_members(tmp_path / "spec.npz", resealed(members(saved), meta))
    with pytest.raises(ModelError) as err:
        load_model(path)
    message = str(err.value)
    assert "\n" not in message
    assert (
        message.startswith(f"{path}: the model's layout is damaged (")
        or message == f"{path}: the model's Q-values do not fit its layout; {ALTERED}"
    )


def test_an_extra_member_is_refused(saved, tmp_path):
    refused(
        rewrite(saved, tmp_path / "extra.npz", payload=np.zeros(3)),
        "the model file holds members qroute never writes (payload); it was altered or damaged",
    )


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
    path = write_members(
        tmp_path / "old.npz",
        {
            "q": arrays["q"].T.copy(),
            "q_stay": arrays["q_stay"],
            "goals": arrays["goals"],
            "indptr": np.zeros(10, np.int64),
            "targets": np.zeros(16, np.int32),
            "metadata": encoded(v1),
        },
    )
    refused(
        path,
        "this model was written by qroute 0.1.0 in model format 1, which qroute 0.2.0 does not read; train it again with 'qroute train LAYOUT'",
    )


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
        write_members(path, dict(arrays, metadata=np.frombuffer(b'{"a":' * 50_000 + b"1" + b"}" * 50_000, np.uint8)))
    elif kind == "truncated":
        path.write_bytes(saved.read_bytes()[:-200])
    elif kind == "format-1":
        write_members(path, dict(arrays, metadata=encoded({"format": "qroute-model", "format_version": 1})))
    return path


COMMANDS = {
    "route": ["route", "L9", "L1"],
    "pairs": ["route", "--pairs", "-"],
    "show-qtable": ["show-qtable", "--format", "csv"],
    "show-rewards": ["show-rewards", "--format", "csv"],
    "show-policy": ["show-policy", "--format", "csv"],
    "check": ["check"],
    "simulate": ["simulate", "L9", "L1", "--trips", "5"],
}


@pytest.mark.parametrize("command", COMMANDS.values(), ids=COMMANDS.keys())
@pytest.mark.parametrize("kind", HOSTILE_FILES)
def test_every_command_refuses_every_hostile_file_in_one_line(run, saved, tmp_path, kind, command):
    path = _hostile(kind, saved, tmp_path)
    result = run([*command, "--model", path], input="L9\tL1\n")
    assert_clean_error(result, 2, startswith=f"{path}: ")


def test_an_unknown_compression_method_is_refused(saved, tmp_path):
    # qroute 0.1 let numpy open such a member: NotImplementedError, a traceback
    data = bytearray(saved.read_bytes())
    central = data.index(b"PK\x01\x02")
    data[central + 10 : central + 12] = (99).to_bytes(2, "little")  # q.npy's method in the central directory
    path = tmp_path / "method-99.npz"
    path.write_bytes(bytes(data))
    refused(path, f"{DAMAGED} (member 'q.npy' is compressed)")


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
        original.layout.spec,
        original.rewards,
        original.slip,
        original.options,
        original.training,
    )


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
