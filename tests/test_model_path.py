"""Where a model may be written, and what survives kills, signals, full disks and concurrent trains.

Only a regular file that is a qroute model, an empty file, or nothing is ever replaced; everything
else is refused before training, exit 2, one line. Device nodes, FIFOs, sockets and links are made
by the tests in their own temporary folders (never the machine's /dev/null).
"""

from __future__ import annotations

import os
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS, ROOT, assert_clean_error

import qroute.learning.training
from qroute.model.trained import load_model

SMALL = LAYOUTS / "small-warehouse.yaml"
TWO = """
    locations: [A, B]
    adjacency:
      A: [B]
"""


@pytest.fixture
def existing(run, tmp_path) -> Path:
    path = tmp_path / "models" / "model.npz"
    path.parent.mkdir()
    result = run(["train", GUITAR, "--model", path])
    assert result.exit_code == 0, result.stderr
    return path


def folder_listing(path: Path) -> list[str]:
    return sorted(os.listdir(path))


def train_refused(run, model: str | Path, message: str) -> None:
    assert_clean_error(run(["train", GUITAR, "--model", model]), 2, f"{model}: {message}")


def assert_train_stopped(result, exit_code: int, message: str) -> None:
    """A train that stopped after it began: its plan line, then one error line, nothing else."""
    assert result.exit_code == exit_code, result.stderr
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith("training '") and result.stderr.count("\n") == 2
    assert result.stderr.endswith(f"\nerror: {message}\n")


def make_node(path: Path, kind: int, device: tuple[int, int] = (0, 0)) -> Path:
    try:
        os.mknod(path, 0o666 | kind, os.makedev(*device))
    except PermissionError:
        pytest.skip("creating device nodes needs root")
    return path


# ----------------------------------------------------------------------------------------------
# Paths refused before training


def test_a_character_device_is_never_replaced(run, tmp_path):
    node = make_node(tmp_path / "null", stat.S_IFCHR, (1, 3))  # a /dev/null of the test's own
    train_refused(run, node, "is a character device, not a regular file; qroute saves its model only to a regular file")
    assert stat.S_ISCHR(os.lstat(node).st_mode)
    assert folder_listing(tmp_path) == ["home", "null", "xdg-data"]


def test_a_block_device_is_never_replaced(run, tmp_path):
    node = make_node(tmp_path / "disk", stat.S_IFBLK, (7, 200))
    train_refused(run, node, "is a block device, not a regular file; qroute saves its model only to a regular file")
    assert stat.S_ISBLK(os.lstat(node).st_mode)


def test_a_fifo_is_never_replaced(run, tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    train_refused(run, fifo, "is a FIFO (named pipe), not a regular file; qroute saves its model only to a regular file")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_socket_is_never_replaced(run, tmp_path):
    path = tmp_path / "sock"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    try:
        train_refused(run, path, "is a socket, not a regular file; qroute saves its model only to a regular file")
        assert stat.S_ISSOCK(os.lstat(path).st_mode)
    finally:
        server.close()


def test_a_directory_is_refused(run, tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    train_refused(run, folder, "is a directory; give a file path for the model")
    assert folder_listing(folder) == []


def test_a_path_ending_in_a_slash_is_refused(run, tmp_path):
    path = f"{tmp_path / 'new'}/"
    train_refused(run, path, "ends with '/', so it names a folder; give a file path for the model")
    assert not (tmp_path / "new").exists()


def test_an_empty_path_is_refused(run):
    assert_clean_error(run(["train", GUITAR, "--model", ""]), 2, "the model path is empty; give a file path for the model")


def test_the_layout_being_trained_is_never_overwritten(run, tmp_path):
    layout = tmp_path / "lay.yaml"
    layout.write_text(GUITAR.read_text())
    before = layout.read_bytes()
    assert_clean_error(
        run(["train", layout, "--model", layout]),
        2,
        f"{layout}: exists and is not a qroute model; qroute replaces only its own model files, so choose another --model path or remove that file",
    )
    assert layout.read_bytes() == before


def test_a_read_only_model_is_not_replaced(run, existing):
    before = existing.read_bytes()
    existing.chmod(0o444)
    train_refused(run, existing, "the model file is read-only; make it writable or choose another --model path")
    assert existing.read_bytes() == before


def test_an_explicit_path_in_a_missing_folder_is_refused(run, tmp_path):
    path = tmp_path / "no" / "such" / "model.npz"
    train_refused(
        run, path, f"the folder {path.parent} does not exist; create it first (qroute creates folders only for its default model location)"
    )
    assert not (tmp_path / "no").exists()


def test_qroute_model_in_a_missing_folder_is_refused(run, tmp_path, monkeypatch):
    path = tmp_path / "missing" / "model.npz"
    monkeypatch.setenv("QROUTE_MODEL", str(path))
    assert_clean_error(
        run(["train", GUITAR]),
        2,
        f"{path}: the folder {path.parent} does not exist; create it first (qroute creates folders only for its default model location)",
    )


def test_a_folder_that_is_not_writable_is_refused(run, tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root may write anywhere")
    folder = tmp_path / "locked"
    folder.mkdir(mode=0o555)
    train_refused(run, folder / "model.npz", "cannot write the model there: permission denied")


def test_an_empty_file_holds_nothing_and_may_be_replaced(run, tmp_path):
    path = tmp_path / "made-by-mktemp"
    path.write_bytes(b"")
    assert run(["train", GUITAR, "--model", path]).exit_code == 0
    assert load_model(path).layout.name == "guitar-factory"


def test_a_model_of_format_1_may_be_replaced(run, tmp_path):
    path = tmp_path / "old.npz"
    np.savez(path, metadata=np.frombuffer(b'{"format": "qroute-model", "format_version": 1}', np.uint8))
    assert run(["train", GUITAR, "--model", path]).exit_code == 0
    assert load_model(path).layout.name == "guitar-factory"


# ----------------------------------------------------------------------------------------------
# Symlinks are written through


def test_a_symlink_is_written_through_and_stays_a_link(run, existing, tmp_path, write_layout, monkeypatch):
    link_folder = tmp_path / "links"
    link_folder.mkdir()
    link = link_folder / "current.npz"
    link.symlink_to(existing)
    renamed = []
    real_replace = os.replace
    monkeypatch.setattr(os, "replace", lambda src, dst: (renamed.append((Path(src).parent, Path(dst))), real_replace(src, dst))[1])
    result = run(["train", write_layout(TWO), "--model", link])
    assert result.exit_code == 0, result.stderr
    assert link.is_symlink() and os.readlink(link) == str(existing)
    assert load_model(existing).layout.names == ("A", "B")
    assert renamed == [(existing.parent, existing)]  # the temporary file sat beside the target
    assert folder_listing(link_folder) == ["current.npz"]
    assert folder_listing(existing.parent) == ["model.npz"]
    assert result.stderr.endswith(f"model saved to {link}\n")


def test_a_dangling_symlink_creates_its_target(run, tmp_path):
    target = tmp_path / "real.npz"
    link = tmp_path / "link.npz"
    link.symlink_to(target)
    assert run(["train", GUITAR, "--model", link]).exit_code == 0
    assert link.is_symlink() and target.is_file()
    assert load_model(link).layout.name == "guitar-factory"


def test_a_symlink_to_a_device_is_refused(run, tmp_path):
    node = make_node(tmp_path / "null", stat.S_IFCHR, (1, 3))
    link = tmp_path / "model.npz"
    link.symlink_to(node)
    train_refused(run, link, "is a character device, not a regular file; qroute saves its model only to a regular file")
    assert link.is_symlink() and stat.S_ISCHR(os.lstat(node).st_mode)


def test_a_symlink_loop_is_refused(run, tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    a.symlink_to(b)
    b.symlink_to(a)
    assert_clean_error(run(["train", GUITAR, "--model", a]), 2, startswith=f"{a}: cannot use this model path: ")


# ----------------------------------------------------------------------------------------------
# Reading never blocks on what is not a file


def qroute_process(args: list, timeout: float = 60, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "qroute", *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=timeout, **kwargs
    )


def test_a_fifo_given_as_the_model_to_read_is_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    started = time.monotonic()
    result = qroute_process(["route", "L9", "L1", "--model", fifo], timeout=30)
    assert time.monotonic() - started < 30
    assert result.returncode == 2
    assert result.stderr == f"error: {fifo}: is a FIFO (named pipe), not a model file\n"


def test_a_device_given_as_the_model_to_read_is_refused(run, tmp_path):
    node = make_node(tmp_path / "zero", stat.S_IFCHR, (1, 5))  # reads as endless zeros
    assert_clean_error(run(["route", "L9", "L1", "--model", node]), 2, f"{node}: is a character device, not a model file")


# ----------------------------------------------------------------------------------------------
# Temporary files of writers that are gone


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_the_next_train_removes_temporary_files_of_dead_writers_only(run, existing):
    folder = existing.parent
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale = folder / f".model.npz.{dead_pid()}.0123456789ab.tmp"
        ours_but_forgotten = folder / f".model.npz.{os.getpid()}.00aa.tmp"  # this process, not writing it
        live = folder / f".model.npz.{alive.pid}.feedbeef.tmp"
        other = folder / f".other.npz.{dead_pid()}.abcd.tmp"  # another model's: not ours to judge
        for path in (stale, ours_but_forgotten, live, other):
            path.write_bytes(b"x" * 1000)
        assert run(["train", GUITAR, "--model", existing, "--seed", "2"]).exit_code == 0
        assert folder_listing(folder) == sorted(["model.npz", live.name, other.name])
    finally:
        alive.kill()
        alive.wait()


KILLED_IN_SAVE = """
import os, signal, sys
import qroute.model.store.writing as writing
real_fsync = os.fsync
def fsync(fd):
    os.kill(os.getpid(), signal.SIGKILL)  # kill -9 in the middle of the save
writing.os.fsync = fsync
sys.argv = ["qroute", "train", sys.argv[1], "--model", sys.argv[2], "--seed", "5"]
from qroute.cli import main
main()
"""


def test_a_save_killed_with_sigkill_leaves_the_model_and_its_temporary_file_goes_next_time(run, existing):
    before = existing.read_bytes()
    killed = subprocess.run([sys.executable, "-c", KILLED_IN_SAVE, str(GUITAR), str(existing)], cwd=ROOT, capture_output=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL
    assert existing.read_bytes() == before
    leftovers = [name for name in folder_listing(existing.parent) if name.endswith(".tmp")]
    assert len(leftovers) == 1 and leftovers[0].startswith(".model.npz.")
    assert run(["train", GUITAR, "--model", existing]).exit_code == 0
    assert folder_listing(existing.parent) == ["model.npz"]


# ----------------------------------------------------------------------------------------------
# Concurrent trains: each completes, one whole model wins, nothing is left behind


def test_concurrent_trains_of_one_path_all_succeed_and_leave_one_complete_model(tmp_path):
    path = tmp_path / "shared.npz"
    seeds = ["1", "2", "3"]
    layouts = [GUITAR, SMALL, GUITAR]
    trains = [
        subprocess.Popen(
            [sys.executable, "-m", "qroute", "train", str(layout), "--model", str(path), "--seed", seed],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for layout, seed in zip(layouts, seeds)
    ]
    readers_ok = 0
    while any(t.poll() is None for t in trains):
        if path.exists():
            load_model(path)  # never half a model, whenever it is read
            readers_ok += 1
        time.sleep(0.01)
    for t in trains:
        _, err = t.communicate()
        assert t.returncode == 0, err
    final = load_model(path)
    assert final.options["seed"] in (1, 2, 3)
    assert folder_listing(tmp_path) == ["home", "shared.npz", "xdg-data"]


# ----------------------------------------------------------------------------------------------
# Signals: SIGTERM like Ctrl-C, and the message says whether the model was replaced


def replace_with_signal(monkeypatch, signum: int, when: str) -> None:
    real_replace = os.replace

    def replace(src, dst):
        if when == "before":
            os.kill(os.getpid(), signum)
        real_replace(src, dst)
        if when == "after":
            os.kill(os.getpid(), signum)

    monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize(
    "signum, code, what", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "interrupted by SIGTERM")], ids=["SIGINT", "SIGTERM"]
)
@pytest.mark.parametrize("when", ["before", "after"])
def test_a_signal_during_the_rename_says_the_model_was_saved(run, existing, write_layout, monkeypatch, signum, code, what, when):
    replace_with_signal(monkeypatch, signum, when)
    result = run(["train", write_layout(TWO), "--model", existing])
    assert_train_stopped(result, code, f"{what}; the model was saved to {existing} before the interruption")
    assert load_model(existing).layout.names == ("A", "B")  # true: it was replaced
    assert folder_listing(existing.parent) == ["model.npz"]


@pytest.mark.parametrize(
    "signum, code, what", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "interrupted by SIGTERM")], ids=["SIGINT", "SIGTERM"]
)
def test_a_signal_while_writing_leaves_the_model_as_it_was(run, existing, write_layout, monkeypatch, signum, code, what):
    before = existing.read_bytes()
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (os.kill(os.getpid(), signum), real_fsync(fd))[1])
    result = run(["train", write_layout(TWO), "--model", existing])
    assert_train_stopped(result, code, f"{what}; the model at {existing} was left as it was")
    assert existing.read_bytes() == before
    assert folder_listing(existing.parent) == ["model.npz"]


def test_a_signal_with_no_model_yet_says_none_was_saved(run, tmp_path, monkeypatch):
    monkeypatch.setattr(qroute.learning.training, "train", lambda *a, **k: os.kill(os.getpid(), signal.SIGTERM))
    path = tmp_path / "fresh.npz"
    assert_train_stopped(run(["train", GUITAR, "--model", path]), 143, f"interrupted by SIGTERM; no model was saved to {path}")
    assert not path.exists()


def test_the_signal_handlers_are_restored_after_train(run, tmp_path):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert run(["train", GUITAR, "--model", tmp_path / "m.npz"]).exit_code == 0
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_sigterm_from_outside_during_training_exits_143_and_keeps_the_model(existing):
    before = existing.read_bytes()
    trainer = subprocess.Popen(
        [sys.executable, "-m", "qroute", "train", str(SMALL), "--model", str(existing), "--episodes", "400000"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first_line = trainer.stderr.readline()  # printed once the plan is made, just before training
    assert first_line.startswith("training 'small-warehouse'")
    time.sleep(0.3)
    trainer.send_signal(signal.SIGTERM)
    _, rest = trainer.communicate(timeout=60)
    assert trainer.returncode == 143
    assert rest == f"error: interrupted by SIGTERM; the model at {existing} was left as it was\n"
    assert existing.read_bytes() == before
    assert folder_listing(existing.parent) == ["model.npz"]


# ----------------------------------------------------------------------------------------------
# Disk full, and the last line of defence


def test_a_full_disk_is_exit_1_and_keeps_the_model(existing):
    before = existing.read_bytes()
    limit = 16_000  # the small warehouse's model is bigger: writing it fails as on a full disk

    def small_disk():
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process

    result = subprocess.run(
        [sys.executable, "-m", "qroute", "train", str(SMALL), "--model", str(existing)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=small_disk,
    )
    assert result.returncode == 1
    assert result.stderr.endswith(f"error: {existing}: cannot write the model: File too large; the model there was left as it was\n")
    assert existing.read_bytes() == before
    assert folder_listing(existing.parent) == ["model.npz"]


def test_q_values_that_are_not_finite_never_replace_a_model(run, existing, monkeypatch):
    before = existing.read_bytes()
    real_train = qroute.learning.training.train

    def overflowing(plan, progress=None):
        model = real_train(plan, progress)
        model.q[3, 2] = np.inf  # as 1.0e+39 distances give in float32
        return model

    monkeypatch.setattr(qroute.learning.training, "train", overflowing)
    result = run(["train", GUITAR, "--model", existing])
    assert result.exit_code == 2
    assert result.stderr.endswith(
        f"error: {existing}: not saved: the training gave Q-values that are not finite numbers for goal 'L3' "
        "(rewards or distances beyond float32's range, about 3.4e38); the model there was left as it was\n"
    )
    assert existing.read_bytes() == before
    assert folder_listing(existing.parent) == ["model.npz"]


@pytest.mark.parametrize(("distance", "precision"), [("1.0e+39", ["--precision", "float32"]), ("1.0e+306", [])])
def test_a_layout_with_distances_beyond_float32_never_costs_the_model(run, existing, write_layout, distance, precision):
    # 1e39 is beyond float32 (auto trains it in float64, tests/test_float32_rules.py); 1e306 beyond both
    before = existing.read_bytes()
    layout = write_layout(f"""
        locations: [A, B]
        adjacency: {{A: {{B: {distance}}}}}
    """)
    result = run(["train", layout, "--model", existing, *precision])
    assert result.exit_code == 2
    assert "Traceback" not in result.stderr and result.stderr.count("error:") == 1
    assert existing.read_bytes() == before
    assert load_model(existing).layout.name == "guitar-factory"


def test_a_target_that_became_a_non_model_during_training_is_not_replaced(run, existing, monkeypatch):
    real_train = qroute.learning.training.train

    def meanwhile(plan, progress=None):
        existing.unlink()
        existing.write_text("someone's notes\n")
        return real_train(plan, progress)

    monkeypatch.setattr(qroute.learning.training, "train", meanwhile)
    result = run(["train", GUITAR, "--model", existing])
    assert result.exit_code == 2
    assert result.stderr.endswith(
        f"error: {existing}: exists and is not a qroute model; qroute replaces only its own model files, "
        "so choose another --model path or remove that file\n"
    )
    assert existing.read_text() == "someone's notes\n"
    assert folder_listing(existing.parent) == ["model.npz"]
