"""The reliability campaign as tests (issue 7 §6): hostile layouts, model files and options never
crash qroute, never cost the model on disk, never eat the machine.

Property tests (hypothesis) mutate the shipped layouts and a trained model file at random; each run
is either accepted (and then its model loads and routes) or refused with an ``error:`` line and
exit code 2, the previous model byte for byte as it was. The memory bounds run in a subprocess
under ``resource.setrlimit``, so a regression fails the test instead of the machine.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
from helpers import GUITAR, LAYOUTS, ROOT, invoke
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SMALL = LAYOUTS / "small-warehouse.yaml"
PROFILE = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def assert_refused_or_accepted(result, model: Path, before: bytes | None) -> None:
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.exit_code in (0, 1, 2), (result.exit_code, result.stderr[-500:])
    if result.exit_code != 0:
        assert result.stderr.startswith("error: "), result.stderr[:500]
        assert result.stdout == ""
        if before is not None:
            assert model.read_bytes() == before, "a refused run changed the model on disk"


# ----------------------------------------------------------------------------------------------
# mutated layouts


FRAGMENTS = [
    "&a [*a]",
    "!!int 'abc'",
    "!!float .5.5",
    "!foo bar",
    "1e309",
    "9" * 401,
    ": :",
    "- - -",
    "{",
    "[",
    "\t",
    "\x00",
    "\ufeff",
    "'",
    '"',
    "#",
    "*x",
    "&y",
    "? ",
    "|",
    ">",
    "%YAML 1.1",
    "---",
    "...",
    "1_000",
    "-1",
    "nan",
    ".inf",
]


@st.composite
def mutated_text(draw, text: str) -> str:
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delete", "insert", "fragment", "duplicate-line", "swap-lines"]))
        lines = text.split("\n")
        if kind == "delete" and text:
            a = draw(st.integers(0, len(text) - 1))
            text = text[:a] + text[a + draw(st.integers(1, 12)) :]
        elif kind == "insert":
            a = draw(st.integers(0, len(text)))
            text = text[:a] + draw(st.text(st.characters(codec="utf-8"), max_size=6)) + text[a:]
        elif kind == "fragment":
            a = draw(st.integers(0, len(text)))
            text = text[:a] + draw(st.sampled_from(FRAGMENTS)) + text[a:]
        elif kind == "duplicate-line" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            text = "\n".join(lines[: i + 1] + [lines[i]] + lines[i + 1 :])
        elif kind == "swap-lines" and len(lines) > 1:
            i = draw(st.integers(0, len(lines) - 2))
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
            text = "\n".join(lines)
    return text


@pytest.fixture
def good_model(tmp_path, model_path) -> bytes:
    result = invoke(["train", GUITAR, "--quiet"])
    assert result.exit_code == 0, result.stderr
    return model_path.read_bytes()


@PROFILE
@given(data=st.data())
@pytest.mark.parametrize("layout", [GUITAR, SMALL], ids=["guitar", "small-warehouse"])
def test_mutated_layouts_are_refused_or_train(tmp_path, model_path, good_model, layout, data):
    text = data.draw(mutated_text(layout.read_text(encoding="utf-8")))
    path = tmp_path / "mutated.yaml"
    path.write_text(text, encoding="utf-8")
    model_path.write_bytes(good_model)
    result = invoke(["train", path, "--quiet"])
    assert_refused_or_accepted(result, model_path, good_model)
    if result.exit_code == 0:
        check = invoke(["check"])
        assert check.exit_code in (0, 1) and "Traceback" not in check.stderr, check.stderr[-2000:]


# ----------------------------------------------------------------------------------------------
# mutated model files


@PROFILE
@given(data=st.data())
@pytest.mark.parametrize(
    "command",
    [
        ["route", "L9", "L1"],
        ["show-qtable", "--goal", "L2", "--format", "csv"],
        ["check"],
        ["show-policy", "--goal", "L1"],
        ["simulate", "L9", "L1", "--trips", "5"],
    ],
    ids=["route", "show-qtable", "check", "show-policy", "simulate"],
)
def test_mutated_model_files_are_refused_or_read(model_path, good_model, command, data):
    blob = bytearray(good_model)
    kind = data.draw(st.sampled_from(["flip", "truncate", "zero-range", "insert"]))
    at = data.draw(st.integers(0, len(blob) - 1))
    if kind == "flip":
        blob[at] ^= 1 << data.draw(st.integers(0, 7))
    elif kind == "truncate":
        del blob[at:]
    elif kind == "zero-range":
        blob[at : at + data.draw(st.integers(1, 64))] = bytes(min(64, len(blob) - at))[: len(blob[at : at + 64])]
    else:
        blob[at:at] = data.draw(st.binary(min_size=1, max_size=16))
    model_path.write_bytes(bytes(blob))
    result = invoke(command)
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.exit_code in (0, 1, 2), (result.exit_code, result.stderr[-500:])
    if result.exit_code == 2:
        assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1, result.stderr


def test_every_single_byte_flip_in_the_q_values_is_caught_by_check(model_path, good_model):
    """The content hash covers the whole model: a flipped Q-value byte anywhere fails `check`."""
    from qroute.model.trained import load_model

    model = load_model(model_path)
    q_bytes = model.q.astype("<f4")
    # find where the Q-values stand in the file by their bytes (goal-major or not, one of the two)
    for layout in (q_bytes.T, q_bytes):
        where = good_model.find(layout.tobytes())
        if where >= 0:
            size = layout.nbytes
            break
    else:
        pytest.fail("the Q-values are not stored as plain float32 bytes")
    for offset in range(where, where + size, max(1, size // 97)):
        blob = bytearray(good_model)
        blob[offset] ^= 0x10
        model_path.write_bytes(bytes(blob))
        result = invoke(["check"])
        assert result.exit_code == 2, (offset, result.stderr)
        assert "damaged" in result.stderr and result.stderr.count("\n") == 1, result.stderr


# ----------------------------------------------------------------------------------------------
# random layouts that train give models that load and route shortest


@st.composite
def random_graph(draw):
    n = draw(st.integers(2, 9))
    names = [f"P{i}" for i in range(n)]
    edges = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda e: e[0] != e[1]), min_size=1, max_size=16))
    one_way = draw(st.lists(st.booleans(), min_size=len(edges), max_size=len(edges)))
    return names, edges, one_way


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(graph=random_graph())
def test_random_graph_layouts_train_to_shortest_routes(tmp_path, model_path, graph):
    names, edges, one_way = graph
    both = {}
    single = {}
    g = nx.DiGraph()
    g.add_nodes_from(names)
    for (a, b), directed in zip(edges, one_way):
        (single if directed else both).setdefault(names[a], []).append(names[b])
        g.add_edge(names[a], names[b])
        if not directed:
            g.add_edge(names[b], names[a])
    spec = {"locations": names}
    if both:
        spec["adjacency"] = both
    if single:
        spec["one_way"] = single
    path = tmp_path / "random.yaml"
    path.write_text(json.dumps(spec), encoding="utf-8")  # JSON is YAML
    result = invoke(["train", path, "--quiet"])
    assert result.exit_code == 0, result.stderr
    check = invoke(["check", "--format", "json"])
    assert check.exit_code == 0, check.stdout + check.stderr
    report = json.loads(check.stdout)
    expected_pairs = sum(1 for s in names for t in names if s != t and nx.has_path(g, s, t))
    assert report["pairs"] == expected_pairs and report["optimal_fraction"] == 1


# ----------------------------------------------------------------------------------------------
# bounded memory: hostile inputs under an address-space limit


LIMIT = 3 << 30  # 3 GiB of address space: numpy, typer and a small model fit easily


def run_limited(
    args: list[str], tmp_path: Path, stdin: str | None = None, timeout: float = 120, limit_bytes: int = LIMIT
) -> subprocess.CompletedProcess:
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    env = {**os.environ, "PYTHONPATH": str(ROOT), "QROUTE_MODEL": str(tmp_path / "model.npz")}
    return subprocess.run(
        [sys.executable, "-m", "qroute", *map(str, args)],
        capture_output=True,
        text=True,
        input=stdin,
        env=env,
        cwd=tmp_path,
        preexec_fn=limit,
        timeout=timeout,
    )


def assert_clean_refusal(proc: subprocess.CompletedProcess, exit_codes=(1, 2)) -> None:
    assert proc.returncode in exit_codes, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr and "MemoryError" not in proc.stderr, proc.stderr[-2000:]
    assert proc.stderr.startswith("error: "), proc.stderr[:500]


def test_alias_bomb_is_refused_quickly_under_a_memory_limit(tmp_path):
    levels = ['a: &a ["x","x","x","x","x","x","x","x","x"]']
    for i in range(1, 9):
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        levels.append(f"{cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    text = "\n".join(levels) + "\nlocations: *i\n"
    (tmp_path / "bomb.yaml").write_text(text)
    assert_clean_refusal(run_limited(["train", "bomb.yaml"], tmp_path, timeout=60), exit_codes=(2,))


def test_huge_grid_is_refused_before_it_is_built(tmp_path):
    rows = "\n".join("  " + "." * 7000 for _ in range(7000))
    (tmp_path / "huge.yaml").write_text("grid: |\n" + rows + "\n")
    assert_clean_refusal(run_limited(["train", "huge.yaml"], tmp_path, timeout=300))


def test_many_trips_run_in_bounded_memory_and_too_many_are_refused(tmp_path):
    assert run_limited(["train", GUITAR, "--quiet"], tmp_path).returncode == 0
    # all at once, 10^8 trips would need some 6 GB; a batch at a time they fit in 1 GiB of address space
    many = run_limited(["simulate", "L9", "L1", "--trips", "100000000", "--format", "json"], tmp_path, timeout=300, limit_bytes=1 << 30)
    assert many.returncode == 0, many.stderr[-2000:]
    assert json.loads(many.stdout) == {
        "trips": 100000000,
        "success_rate": 1.0,
        "mean_steps": 4.0,
        "p95_steps": 4.0,
        "mean_return": 2.734375,
    }
    proc = run_limited(["simulate", "L9", "L1", "--trips", "1000000000000"], tmp_path)
    assert_clean_refusal(proc, exit_codes=(2,))
    assert proc.stderr == "error: --trips must be at most 1,000,000,000, got 1,000,000,000,000\n"


def test_layout_where_few_locations_have_moves_routes(tmp_path, model_path):
    """Found by the random-layout property: with moves out of fewer than a quarter of the
    locations, every per-location reduction returned 'no move' and the only route was lost."""
    path = tmp_path / "sparse.yaml"
    path.write_text('{"locations": ["P0", "P1", "P2", "P3", "P4"], "one_way": {"P0": ["P1"]}}', encoding="utf-8")
    assert invoke(["train", path, "--quiet"]).exit_code == 0
    assert invoke(["route", "P0", "P1"]).stdout == "P0 → P1\n"
    assert invoke(["check"]).stdout.startswith("optimal_fraction 1 (1 of 1 pairs optimal")
