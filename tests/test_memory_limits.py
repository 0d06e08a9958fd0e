"""Memory checks that respect the process's own limits (issue 21): the address-space limit and the
control group's limit count, not only the machine's free memory; an allocation that still fails is
the one-line resource error, exit 1, with the old model kept."""

from __future__ import annotations

import re
import resource

import numpy as np
import pytest
from helpers import GUITAR, invoke
from test_campaign import run_limited

import qroute.learning.memory
import qroute.learning.training
from qroute.learning.memory import MemoryBound, available_memory, memory_bounds

AS_LIMIT = 4_000_000_000


def _open_map(path, side=107):
    path.write_text("type octile\nheight %d\nwidth %d\nmap\n" % (side, side) + ("." * side + "\n") * side)
    return path


def test_the_address_space_limit_bounds_the_available_memory(monkeypatch):
    monkeypatch.setattr(resource, "getrlimit", lambda which: (3 << 30, 3 << 30) if which == resource.RLIMIT_AS else (-1, -1))
    monkeypatch.setattr(qroute.learning.memory, "_address_space_used", lambda: 1 << 30)
    bounds = memory_bounds()
    assert MemoryBound(2 << 30, "the process's address-space limit") in bounds
    assert available_memory() <= 2 << 30


def test_a_cgroup_v2_limit_bounds_the_available_memory(monkeypatch, tmp_path):
    group = tmp_path / "job"
    group.mkdir()
    (group / "memory.max").write_text("1000000000\n")
    (group / "memory.current").write_text("400000000\n")
    (tmp_path / "memory.max").write_text("max\n")
    monkeypatch.setattr(qroute.learning.memory, "_CGROUP_ROOT", tmp_path)
    monkeypatch.setattr(qroute.learning.memory, "_own_cgroups", lambda: [("", "/job")])
    assert MemoryBound(600_000_000, "the control group's memory limit") in memory_bounds()
    assert available_memory() <= 600_000_000


def test_a_cgroup_v1_limit_bounds_the_available_memory(monkeypatch, tmp_path):
    group = tmp_path / "memory" / "job"
    group.mkdir(parents=True)
    (group / "memory.limit_in_bytes").write_text("2000000000\n")
    (group / "memory.usage_in_bytes").write_text("500000000\n")
    monkeypatch.setattr(qroute.learning.memory, "_CGROUP_ROOT", tmp_path)
    monkeypatch.setattr(qroute.learning.memory, "_own_cgroups", lambda: [("memory", "/job")])
    assert MemoryBound(1_500_000_000, "the control group's memory limit") in memory_bounds()


def test_no_limit_leaves_the_machines_free_memory(monkeypatch, tmp_path):
    (tmp_path / "memory" / "job").mkdir(parents=True)
    (tmp_path / "memory" / "job" / "memory.limit_in_bytes").write_text(str((1 << 63) - 4096))
    monkeypatch.setattr(qroute.learning.memory, "_CGROUP_ROOT", tmp_path)
    monkeypatch.setattr(qroute.learning.memory, "_own_cgroups", lambda: [("memory", "/job")])
    monkeypatch.setattr(resource, "getrlimit", lambda which: (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    assert [b.what for b in memory_bounds()] == ["the machine's free memory"]


def test_training_under_an_address_space_limit_is_refused_before_it_starts(tmp_path):
    """The reproducer: prlimit --as=4000000000 qroute train on a 107x107 open map died in
    _ArrayMemoryError from moves.py after passing the pre-check."""
    assert invoke(["train", GUITAR, "--model", tmp_path / "model.npz"]).exit_code == 0
    before = (tmp_path / "model.npz").read_bytes()
    _open_map(tmp_path / "open107.map")
    proc = run_limited(["train", "open107.map"], tmp_path, timeout=120, limit_bytes=AS_LIMIT)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "MemoryError" not in proc.stderr
    assert re.fullmatch(
        r"error: training 11,449 goals on 'open107' \(11,449 locations, 45,368 moves\) needs about [\d.]+ GB of memory, "
        r"more than the [\d.]+ GB available; train at most about [\d,]+ goals at a time with --goal\n",
        proc.stderr,
    ), proc.stderr
    assert (tmp_path / "model.npz").read_bytes() == before


def test_an_allocation_that_still_fails_is_one_line_and_the_model_is_kept(tmp_path, monkeypatch):
    model = tmp_path / "model.npz"
    assert invoke(["train", GUITAR, "--model", model]).exit_code == 0
    before = model.read_bytes()

    def too_big(*args, **kwargs):
        return np.empty(1 << 60, dtype=np.uint8)  # numpy's _ArrayMemoryError

    monkeypatch.setattr(qroute.learning.training, "_temporal_difference", too_big)
    result = invoke(["train", GUITAR, "--model", model, "--quiet"])
    assert result.exit_code == 1
    assert re.fullmatch(
        r"error: out of memory: could not allocate 1\.00 EiB; about [\d.]+ [GM]B is left \([a-z' -]+\); "
        r"the model file is unchanged\n",
        result.stderr,
    ), result.stderr
    assert model.read_bytes() == before


@pytest.mark.parametrize("command", [["check"], ["route", "L9", "L1"]])
def test_an_allocation_failure_in_other_commands_is_one_line(tmp_path, monkeypatch, command):
    model = tmp_path / "model.npz"
    assert invoke(["train", GUITAR, "--model", model]).exit_code == 0

    def fail(*args, **kwargs):
        raise MemoryError()

    import qroute.model.trained

    monkeypatch.setattr(qroute.model.trained, "open_model", fail)
    monkeypatch.setattr(qroute.model.trained, "load_model", fail)
    result = invoke([*command, "--model", model])
    assert result.exit_code == 1
    assert re.fullmatch(
        r"error: out of memory: an allocation failed; about [\d.]+ [GM]B is left \([a-z' -]+\); the model file is unchanged\n",
        result.stderr,
    ), result.stderr
