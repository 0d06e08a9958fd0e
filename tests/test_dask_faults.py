"""Dask faults end in one line (issue 21): a peer that accepts and never answers, a peer that
announces a huge message, --workers beyond what the machine can start, --scheduler '', and a run
whose local workers all die. Fake peers listen on 127.0.0.1 only; every case is bounded in time."""

from __future__ import annotations

import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("distributed")

from helpers import GUITAR, ROOT, invoke  # noqa: E402

import qroute.learning.peers  # noqa: E402
from qroute.learning.cluster import max_workers  # noqa: E402


class FakePeer:
    """A TCP server on 127.0.0.1 that accepts connections and answers each with ``answer`` bytes
    (or nothing), then holds it open until closed."""

    def __init__(self, answer: bytes = b""):
        self.answer = answer
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.held: list[socket.socket] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _serve(self):
        self.server.settimeout(0.2)
        while not self.stop.is_set():
            try:
                peer, _ = self.server.accept()
            except OSError:
                continue
            self.held.append(peer)
            if self.answer:
                try:
                    peer.sendall(self.answer)
                except OSError:
                    pass

    def close(self):
        self.stop.set()
        self.thread.join(5)
        for peer in self.held:
            peer.close()
        self.server.close()


@pytest.fixture
def peer(request):
    fake = FakePeer(request.param)
    yield fake
    fake.close()


@pytest.fixture
def old_model(tmp_path):
    model = tmp_path / "model.npz"
    assert invoke(["train", GUITAR, "--model", model, "-q"]).exit_code == 0
    return model


@pytest.mark.parametrize("peer", [b""], indirect=True)
def test_a_peer_that_never_answers_is_one_line_within_the_handshake_timeout(peer, old_model, monkeypatch):
    monkeypatch.setattr(qroute.learning.peers, "HANDSHAKE_SECONDS", 2.0)
    before = old_model.read_bytes()
    started = time.monotonic()
    result = invoke(["train", GUITAR, "--model", old_model, "--scheduler", peer.address])
    assert time.monotonic() - started < 10
    assert (result.exit_code, result.stderr) == (
        2,
        f"error: the Dask scheduler at '{peer.address}' accepted the connection but sent no Dask handshake within 2 s\n",
    )
    assert old_model.read_bytes() == before


@pytest.mark.parametrize("peer", [struct.pack("<Q", 2**60)], indirect=True)
def test_a_peer_announcing_a_huge_message_is_one_line(peer, old_model):
    before = old_model.read_bytes()
    started = time.monotonic()
    result = invoke(["train", GUITAR, "--model", old_model, "--scheduler", peer.address])
    assert time.monotonic() - started < 10
    assert (result.exit_code, result.stderr) == (
        2,
        f"error: the Dask scheduler at '{peer.address}' announced a first message of "
        "1,152,921,504,606,846,976 bytes, more than the 1,048,576 a Dask handshake may have: "
        "it is not a Dask scheduler, or not one qroute can talk to\n",
    )
    assert old_model.read_bytes() == before


@pytest.mark.parametrize("peer", [struct.pack("<Q", 16) + b"\xff" * 16], indirect=True)
def test_a_peer_answering_garbage_is_one_line(peer, old_model):
    before = old_model.read_bytes()
    result = invoke(["train", GUITAR, "--model", old_model, "--scheduler", peer.address])
    assert (result.exit_code, result.stderr) == (
        2,
        f"error: the Dask scheduler at '{peer.address}' answered with something that is not a Dask handshake\n",
    )
    assert old_model.read_bytes() == before


@pytest.mark.parametrize("peer", [struct.pack("<Q", 100) + b"x" * 10], indirect=True)
def test_a_peer_that_stops_mid_handshake_is_one_line(peer, old_model, monkeypatch):
    monkeypatch.setattr(qroute.learning.peers, "HANDSHAKE_SECONDS", 1.0)
    result = invoke(["train", GUITAR, "--model", old_model, "--scheduler", peer.address])
    assert (result.exit_code, result.stderr) == (
        2,
        f"error: the Dask scheduler at '{peer.address}' accepted the connection but sent no Dask handshake within 1 s\n",
    )


def test_a_real_scheduler_passes_the_probe():
    import distributed

    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None, protocol="tcp", host="127.0.0.1") as cluster:
        qroute.learning.peers.probe_scheduler(cluster.scheduler_address)


@pytest.mark.parametrize("workers, got", [("1" + "0" * 30, "a number of 31 digits"), (str(10**6), "1,000,000")])
def test_workers_beyond_what_the_machine_can_start_are_refused(workers, got, old_model):
    before = old_model.read_bytes()
    result = invoke(["train", GUITAR, "--model", old_model, "--workers", workers])
    bound = max_workers()
    assert (result.exit_code, result.stderr) == (
        2,
        f"error: --workers must be at most {bound:,} on this machine (4 per CPU, 268 MB of available memory each), got {got}\n",
    )
    assert old_model.read_bytes() == before


def test_the_workers_bound_follows_the_cpus_and_memory(monkeypatch):
    import qroute.learning.memory

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2})
    monkeypatch.setattr(qroute.learning.memory, "available_memory", lambda: 1 << 40)
    assert max_workers() == 12
    monkeypatch.setattr(qroute.learning.memory, "available_memory", lambda: 600 << 20)
    assert max_workers() == 2


def test_an_empty_scheduler_is_refused_not_trained_locally(old_model):
    before = old_model.read_bytes()
    result = invoke(["train", GUITAR, "--model", old_model, "--scheduler", ""])
    assert (result.exit_code, result.stderr) == (
        2,
        "error: --scheduler needs the address of a running Dask scheduler (such as tcp://10.0.0.5:8786), got an empty one\n",
    )
    assert old_model.read_bytes() == before


def test_a_run_whose_local_workers_all_die_ends_in_one_line(tmp_path, old_model):
    """Both workers of a local cluster killed (their nannies start new ones at new addresses): the
    run ends within the lost-workers wait with its one line, the old model kept (hung past 240 s)."""
    from test_shards import busy_worker_processes, slow_layout

    layout, options = slow_layout(tmp_path)
    before = old_model.read_bytes()
    child = subprocess.Popen(
        [sys.executable, "-m", "qroute", "train", layout, "--model", old_model, "--workers", "2", *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    try:
        victims = busy_worker_processes(child.pid)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not all(p.cpu_times().user > 4.0 for p in victims):
            time.sleep(0.2)  # past their start-up: training
        for victim in victims:
            os.kill(victim.pid, signal.SIGKILL)
        started = time.monotonic()
        out, err = child.communicate(timeout=150)
        waited = time.monotonic() - started
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 1, err
    assert "Traceback" not in err, err
    assert err.splitlines()[-1] in (
        "error: every Dask worker the run started with died, and the cluster did not go on within 30 s; the model there was left as it was",
        # (Dask may instead give up on a shard first: its allowed failures)
    ) or err.splitlines()[-1].startswith("error: a Dask worker died while "), err
    print(f"ended {waited:.1f} s after the kill: {err.splitlines()[-1]}")
    assert waited < 120
    assert old_model.read_bytes() == before
    assert sorted(p.name for p in tmp_path.glob("*.npz*")) == ["model.npz"]
