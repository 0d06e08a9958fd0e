"""Every option that names a file to write (simulate --log, --image on route/show-policy/show-values/
simulate, train --curve) refuses the same kinds of targets, before any work, in one line, and
leaves the model and the layout byte for byte as they were (issue 21)."""

from __future__ import annotations

import os
import shutil
import socket
import stat
import tempfile
from pathlib import Path

import pytest
from helpers import LAYOUTS, assert_clean_error, invoke

pytest.importorskip("matplotlib")

LAYOUT = """
name: three
locations: [A, B, C]
adjacency:
  A: [B]
  B: [A, C]
  C: [B]
"""

WRITERS = {
    "simulate --log": ("--log", ".csv", lambda t: ["simulate", "A", "C", "--trips", "2", "--log", t]),
    "simulate --image": ("--image", ".png", lambda t: ["simulate", "A", "C", "--trips", "2", "--image", t]),
    "route --image": ("--image", ".png", lambda t: ["route", "A", "C", "--image", t]),
    "show-policy --image": ("--image", ".png", lambda t: ["show-policy", "--goal", "C", "--image", t]),
    "show-values --image": ("--image", ".png", lambda t: ["show-values", "--goal", "C", "--image", t]),
    "train --curve": ("--curve", ".png", None),  # trains the site's layout again
}


class Site:
    def __init__(self, folder: Path, model: Path):
        self.folder, self.model = folder, model
        self.layout = folder / "three.yaml"
        self.layout.write_text(LAYOUT.lstrip(), encoding="utf-8")
        result = invoke(["train", self.layout, "--model", model, "-q"])
        assert result.exit_code == 0, result.stderr
        self.model_bytes = model.read_bytes()
        self.layout_bytes = self.layout.read_bytes()

    def args(self, writer: str, target) -> list:
        option, _, make = WRITERS[writer]
        if make is None:
            return ["train", self.layout, "--model", self.model, "-q", option, target]
        return [*make(target), "--model", self.model]

    def untouched(self) -> None:
        assert self.model.read_bytes() == self.model_bytes
        assert self.layout.read_bytes() == self.layout_bytes
        leftovers = [p.name for p in self.folder.rglob("*.tmp")]
        assert leftovers == []


@pytest.fixture
def site(tmp_path, model_path) -> Site:
    return Site(tmp_path, model_path)


def _refused(site: Site, writer: str, target, message: str) -> None:
    option = WRITERS[writer][0]
    result = invoke(site.args(writer, target))
    assert_clean_error(result, 2, f"{option} '{target}': {message}")
    site.untouched()


# What each kind of target is, made in the test's folder; returns the target path.


def _symlink_to_model(site, ext):
    link = site.folder / f"link{ext}"
    link.symlink_to(site.model)
    return link


def _hardlink_to_model(site, ext):
    link = site.folder / f"hard{ext}"
    os.link(site.model, link)
    return link


def _other_model(site, ext):
    other = site.folder / f"other{ext}"
    shutil.copyfile(site.model, other)
    return other


def _layout_by_content(site, ext):
    other = site.folder / f"copy-of-layout{ext}"
    other.write_text(LAYOUT.lstrip(), encoding="utf-8")
    return other


def _map_by_content(site, ext):
    other = site.folder / f"floor{ext}"
    shutil.copyfile(LAYOUTS / "cross-dock.map", other)
    return other


def _read_only(site, ext):
    path = site.folder / f"kept{ext}"
    path.write_text("old\n")
    path.chmod(0o444)
    return path


def _fifo(site, ext):
    path = site.folder / f"pipe{ext}"
    os.mkfifo(path)
    return path


def _folder(site, ext):
    path = site.folder / f"folder{ext}"
    path.mkdir()
    return path


def _missing_folder(site, ext):
    return site.folder / "missing" / f"out{ext}"


def _long_name(site, ext):
    return site.folder / ("n" * 300 + ext)


def _long_path(site, ext):
    return site.folder / "/".join(["d" * 200] * 21) / f"out{ext}"


KINDS = {
    "a symlink to the model": (_symlink_to_model, "is the model of this run; choose another file for {option}"),
    "a hard link to the model": (_hardlink_to_model, "is the model of this run; choose another file for {option}"),
    "another model": (_other_model, "is a qroute model; qroute never replaces a model with {option}'s output, so choose another file"),
    "a YAML layout by content": (
        _layout_by_content,
        "is a layout file; qroute never replaces a layout with {option}'s output, so choose another file",
    ),
    "a MovingAI map by content": (
        _map_by_content,
        "is a layout file; qroute never replaces a layout with {option}'s output, so choose another file",
    ),
    "a read-only file": (_read_only, "the file is read-only; make it writable or choose another file"),
    "a FIFO": (_fifo, "is a FIFO (named pipe); qroute writes {option} only to a regular file"),
    "a folder": (_folder, "is a directory; give {name}"),
    "a missing folder": (_missing_folder, "there is no directory '{parent}' to write it in"),
    "a name over NAME_MAX": (_long_name, "a part of the name is {longest} bytes long; the file system holds at most 255"),
    "a path over PATH_MAX": (_long_path, "the path is {length} bytes long; the file system holds at most 4,096"),
}


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("writer", list(WRITERS))
def test_every_writing_option_refuses_every_kind_of_target(site, writer, kind):
    option, ext, _ = WRITERS[writer]
    make, message = KINDS[kind]
    target = make(site, ext)
    before = os.lstat(target) if os.path.lexists(target) else None
    content = target.read_bytes() if before is not None and stat.S_ISREG(os.stat(target).st_mode) else None
    name = "a file name ending in .png or .svg" if option != "--log" else "a file name"
    text = str(target)
    expected = message.format(
        option=option, name=name, parent=os.path.dirname(text), longest=f"{len(target.name):,}", length=f"{len(os.fsencode(text)):,}"
    )
    option_shown = f"{option} '{target}'" if len(text) <= 200 else f"{option} '{text[:200]}' (cut; {len(text):,} characters)"
    result = invoke(site.args(writer, target))
    assert_clean_error(result, 2, f"{option_shown}: {expected}")
    site.untouched()
    if before is not None:
        after = os.lstat(target)
        assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
        if content is not None:
            assert target.read_bytes() == content


@pytest.mark.parametrize("writer", list(WRITERS))
def test_a_socket_is_refused(site, writer):
    option, ext, _ = WRITERS[writer]
    short = Path(tempfile.mkdtemp(prefix="qr", dir="/tmp"))
    try:
        path = short / f"s{ext}"
        server = socket.socket(socket.AF_UNIX)
        server.bind(str(path))
        try:
            _refused(site, writer, path, f"is a socket; qroute writes {option} only to a regular file")
        finally:
            server.close()
    finally:
        shutil.rmtree(short)


@pytest.mark.parametrize("writer", list(WRITERS))
def test_a_character_device_is_refused(site, writer):
    option, ext, _ = WRITERS[writer]
    path = site.folder / f"null{ext}"
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError):
        pytest.skip("cannot make a device node here")
    _refused(site, writer, path, f"is a character device; qroute writes {option} only to a regular file")


@pytest.mark.parametrize("writer", [w for w in WRITERS if w != "simulate --log"])
def test_the_model_itself_is_refused_by_name(site, writer, tmp_path):
    option = WRITERS[writer][0]
    model = tmp_path / "model.png"  # a model may have any name
    shutil.copyfile(site.model, model)
    site.model, site.model_bytes = model, model.read_bytes()
    _refused(site, writer, model, f"is the model of this run; choose another file for {option}")


def test_the_trip_log_refuses_the_model_itself(site):
    _refused(site, "simulate --log", site.model, "is the model of this run; choose another file for --log")


def test_the_trip_log_refuses_a_layout_by_extension(site):
    _refused(
        site, "simulate --log", site.layout, "is a layout file; qroute never replaces a layout with --log's output, so choose another file"
    )


def test_the_curve_refuses_the_layout_being_trained(site):
    link = site.folder / "lay.png"
    link.symlink_to(site.layout)
    _refused(site, "train --curve", link, "is the layout of this run; choose another file for --curve")


def test_the_curve_refuses_a_model_that_does_not_exist_yet_under_the_same_name(site, tmp_path):
    target = tmp_path / "new.png"
    result = invoke(["train", site.layout, "--model", target, "-q", "--curve", target])
    assert_clean_error(result, 2, f"--curve '{target}': is the model of this run; choose another file for --curve")
    assert not target.exists()


def test_the_log_and_the_image_of_one_run_must_differ(site, tmp_path):
    target = tmp_path / "both.png"
    result = invoke(["simulate", "A", "C", "--log", target, "--image", target, "--model", site.model])
    assert_clean_error(result, 2, f"--log '{target}': is the --image file of this run; choose another file for --log")
    site.untouched()


def test_a_trailing_slash_and_an_empty_name_are_refused_by_the_log(site):
    _refused(site, "simulate --log", f"{site.folder}/", "ends with '/', so it names a folder; give a file name")
    assert_clean_error(invoke(site.args("simulate --log", "")), 2, "--log: the path is empty; give a file name")
    site.untouched()


# What is written, and how.


def test_the_trip_log_replaces_an_old_log_through_a_rename_keeping_its_mode(site, tmp_path):
    log = tmp_path / "trips.csv"
    log.write_text("old\n")
    log.chmod(0o640)
    inode = log.stat().st_ino
    result = invoke(["simulate", "A", "C", "--trips", "2", "--log", log, "--model", site.model])
    assert result.exit_code == 0, result.stderr
    assert log.read_text().startswith("trip,location,reward\n1,A,")
    assert stat.S_IMODE(log.stat().st_mode) == 0o640
    assert log.stat().st_ino != inode  # a new file renamed over the old one
    site.untouched()


def test_a_symlink_to_an_old_log_is_written_through(site, tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    result = invoke(["simulate", "A", "C", "--trips", "2", "--log", link, "--model", site.model])
    assert result.exit_code == 0, result.stderr
    assert link.is_symlink() and real.read_text().startswith("trip,location,reward\n")


def test_a_run_that_fails_leaves_the_old_log_whole(site, tmp_path, monkeypatch):
    import qroute.checking.montecarlo

    log = tmp_path / "trips.csv"
    log.write_text("old\n")

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(qroute.checking.montecarlo, "run_trips", broken)
    result = invoke(["simulate", "A", "C", "--log", log, "--model", site.model])
    assert result.exit_code == 130
    assert log.read_text() == "old\n"
    site.untouched()


def test_log_dash_is_still_stdout(site):
    result = invoke(["simulate", "A", "C", "--trips", "1", "--log", "-", "--model", site.model])
    assert result.exit_code == 0, result.stderr
    assert result.stdout.startswith("trip,location,reward\n1,A,")
    assert result.stderr.startswith("trips 1\n")


def test_a_picture_replaces_an_old_picture(site, tmp_path):
    picture = tmp_path / "route.png"
    picture.write_bytes(b"old")
    picture.chmod(0o600)
    result = invoke(["route", "A", "C", "--image", picture, "--model", site.model])
    assert result.exit_code == 0, result.stderr
    assert picture.read_bytes().startswith(b"\x89PNG")
    assert stat.S_IMODE(picture.stat().st_mode) == 0o600
    site.untouched()


def test_a_model_put_there_while_the_work_ran_is_not_replaced(site, tmp_path):
    from qroute.errors import OptionError
    from qroute.output.writing import check_output, open_output

    target = tmp_path / "late.csv"
    checked = check_output(target, "--log", [("the model", site.model)])
    with pytest.raises(OptionError) as err, open_output(checked, what="the trip log") as f:
        f.write("trip,location,reward\n")
        shutil.copyfile(site.model, target)
    assert str(err.value) == f"--log '{target}': a model or a layout appeared there while qroute worked; nothing was written"
    assert target.read_bytes() == site.model_bytes
    site.untouched()


@pytest.mark.parametrize(
    ("name", "content", "layout"),
    [
        ("site.YAML", "anything\n", True),
        ("site.yml", "", True),
        ("den.map", "x", True),
        ("den.map.scen", "x", True),
        ("notes.txt", "type octile\nheight 1\n", True),
        ("notes.txt", "version 1\n0\tden.map\n", True),
        ("notes.txt", "# a site\nlocations: [A, B]\n", True),
        ("notes.txt", "name: x\ngrid: |\n  ..\n", True),
        ("trips.csv", "trip,location,reward\n1,A,0\n", False),
        ("old.png", "\x89PNG\r\n", False),
        ("notes.txt", "  locations: indented, not a top-level key\n", False),
    ],
)
def test_what_is_taken_for_a_layout(tmp_path, name, content, layout):
    from qroute.output.writing import is_layout_file

    path = tmp_path / name
    path.write_text(content, encoding="utf-8")
    assert is_layout_file(path) is layout
