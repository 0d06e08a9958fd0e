"""Every line-oriented input (route --pairs FILE|-, values TRIPS|-) is read by one capped reader:
64 MiB like layouts, regular files and pipes only, not-UTF-8 in one line (issue 21)."""

from __future__ import annotations

import os
import threading

import pytest
from helpers import assert_clean_error

import qroute.files.reading
from qroute.errors import LayoutError
from qroute.layouts.layout import load_layout


@pytest.fixture
def small_cap(monkeypatch):
    monkeypatch.setattr(qroute.files.reading, "INPUT_LIMIT", 64)


def test_the_cap_is_64_mib():
    assert qroute.files.reading.INPUT_LIMIT == 64 << 20


@pytest.mark.parametrize("command", [["route", "--pairs"], ["values"]])
def test_a_file_just_over_the_cap_is_refused_unread_in_exact_bytes(run, trained_guitar, tmp_path, command):
    path = tmp_path / "huge.txt"
    with open(path, "wb") as f:  # sparse: 64 MiB and one byte long, nothing written
        f.truncate((64 << 20) + 1)
    assert_clean_error(run([*command, path]), 2, f"{path}: the file is 67,108,865 bytes, more than the 67,108,864 bytes qroute reads")


def test_a_layout_just_over_the_cap_says_the_bytes_too(tmp_path):
    path = tmp_path / "huge.yaml"
    with open(path, "wb") as f:
        f.truncate((64 << 20) + 1)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value) == f"{path}: the layout file is 67,108,865 bytes, more than the 67,108,864 bytes qroute reads"


@pytest.mark.parametrize("command", [["route", "--pairs", "-"], ["values", "-"]])
def test_stdin_over_the_cap_is_refused(run, trained_guitar, small_cap, command):
    assert_clean_error(run(command, input="L9\tL1\n" * 20), 2, "stdin: the input is more than the 64 bytes qroute reads")


def test_stdin_at_the_cap_is_read(run, trained_guitar, small_cap):
    text = "L9\tL1\n" * 10  # 60 bytes
    result = run(["route", "--pairs", "-"], input=text)
    assert result.exit_code == 0, result.stderr
    assert len(result.stdout.splitlines()) == 10


@pytest.mark.parametrize("command", [["route", "--pairs"], ["values"]])
def test_a_fifo_is_read_up_to_the_cap(run, trained_guitar, small_cap, tmp_path, command):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)

    def feed():
        try:
            with open(fifo, "w") as f:
                f.write("L9\tL1\n" * 100)
        except BrokenPipeError:
            pass

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    assert_clean_error(run([*command, fifo]), 2, f"{fifo}: the input is more than the 64 bytes qroute reads")
    writer.join(timeout=10)


def test_a_fifo_of_pairs_is_routed(run, trained_guitar, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    writer = threading.Thread(target=lambda: fifo.write_text("L9\tL1\nL8\tL1\n"), daemon=True)
    writer.start()
    result = run(["route", "--pairs", fifo])
    writer.join(timeout=10)
    assert result.exit_code == 0, result.stderr
    assert len(result.stdout.splitlines()) == 2


@pytest.mark.parametrize("command", [["route", "--pairs"], ["values"]])
def test_a_device_is_refused_without_reading(run, trained_guitar, command):
    assert_clean_error(run([*command, "/dev/zero"]), 2, "/dev/zero: is not a regular file (it is a character device); give a file")


@pytest.mark.parametrize("command", [["route", "--pairs"], ["values"]])
def test_a_folder_is_refused(run, trained_guitar, tmp_path, command):
    assert_clean_error(run([*command, tmp_path]), 2, f"{tmp_path}: is a directory, not a file")


@pytest.mark.parametrize("command", [["route", "--pairs"], ["values"]])
def test_not_utf8_is_one_line(run, trained_guitar, tmp_path, command):
    path = tmp_path / "latin1.txt"
    path.write_bytes("L9\tcaf\xe9\n".encode("latin-1"))
    assert_clean_error(run([*command, path]), 2, f"{path}: not a text file (it is not UTF-8)")


@pytest.mark.parametrize("command", [["route", "--pairs", "-"], ["values", "-"]])
def test_not_utf8_on_stdin_is_one_line(run, trained_guitar, command):
    from typer.testing import CliRunner

    from qroute.cli import app

    result = CliRunner().invoke(app, command, input=b"L9\tcaf\xe9\n")
    assert result.exit_code == 2
    assert result.stderr == "error: stdin: not a text file (it is not UTF-8)\n"


def test_a_carriage_return_inside_a_quoted_csv_field_is_kept(run, tmp_path, write_layout):
    layout = write_layout('locations: ["a\\rb", "c"]\nadjacency:\n  "a\\rb": [c]\n')
    assert run(["train", layout, "-q"]).exit_code == 0
    pairs = tmp_path / "pairs.csv"
    pairs.write_bytes(b'start,goal\r\n"a\rb",c\r\n')
    result = run(["route", "--pairs", pairs, "--format", "json"])
    assert result.exit_code == 0, result.stderr
    assert '"start": "a\\rb"' in result.stdout
