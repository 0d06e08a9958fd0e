"""Every file qroute writes besides its model (trip logs, pictures, learning curves, and any future
``--output``): checked before any work, written through a temporary file and a rename.

``check_output`` refuses, each with a one-line ``OptionError`` naming the option and the path:

- an empty path, or one ending in ``/``;
- a name the file system cannot hold (a component longer than NAME_MAX bytes, a path longer than
  PATH_MAX bytes);
- a folder, a FIFO, a device or a socket (only a regular file is ever replaced);
- the same file (device and inode, through symbolic and hard links) as an input of the run: the
  model, the layout, a pairs file, a scenario file, or another output of the same run;
- an existing qroute model (of any format version) or an existing layout file (``is_layout_file``);
- a read-only file;
- a missing folder, or a folder qroute may not write in.

``open_output`` then writes to ``.<name>.<random>.tmp`` beside the file, fsyncs it, gives it the
old file's mode (``qroute.model.location.kept_mode``) and renames it over the file; a symbolic link is
written through (its target is replaced, the link stays). A run that fails or is interrupted
removes its temporary file and leaves the old file whole. The target is checked again just before
the rename, so a model or layout put there while the work ran is not replaced either.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import re
import stat
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from qroute.errors import OptionError, StorageError, shown

PATH_LIMIT = 200  # characters of a path shown in a message
NAME_MAX = 255  # bytes of one path component, where the file system does not say
PATH_MAX = 4096  # bytes of a whole path, likewise

# An existing file with one of these extensions is taken for a layout and never replaced, whatever
# it holds; so is a file of any name that starts like a MovingAI map or scenario file, or whose
# first 64 KiB hold a YAML layout's top-level key (a line starting "locations:", "grid:" or "map:").
LAYOUT_EXTENSIONS = (".yaml", ".yml", ".map", ".scen")
_LAYOUT_STARTS = (b"type ", b"version ")
_LAYOUT_KEYS = re.compile(rb"^(locations|grid|map)[ \t]*:", re.MULTILINE)
_SNIFF_BYTES = 1 << 16


@dataclass(frozen=True)
class OutputTarget:
    """A checked place to write: ``path`` as the user named it, ``file`` the regular file replaced
    (a symbolic link's target), ``option`` the option that named it (for messages)."""

    option: str
    path: Path
    file: Path
    existed: bool


def _where(option: str, path: str) -> str:
    return f"{option} {shown(path, PATH_LIMIT)}"


def _file_kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _name_limits(folder: str) -> tuple[int, int]:
    try:
        name_max = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = NAME_MAX
    try:
        path_max = os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError):
        path_max = PATH_MAX
    return name_max if name_max > 0 else NAME_MAX, path_max if path_max > 0 else PATH_MAX


def is_layout_file(path: str | os.PathLike) -> bool:
    """Whether the existing regular file at ``path`` is taken for a layout: it has one of the layout
    extensions (.yaml, .yml, .map, .scen, any case), or its first line starts with ``type`` (a
    MovingAI map) or ``version`` (a MovingAI scenario), or a line of its first 64 KiB starts with a
    YAML layout's top-level key ``locations:``, ``grid:`` or ``map:``."""
    if Path(path).suffix.lower() in LAYOUT_EXTENSIONS:
        return True
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return False
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        head = os.read(fd, _SNIFF_BYTES)
    except OSError:
        return False
    finally:
        os.close(fd)
    head = head.lstrip(b"\xef\xbb\xbf")
    return head.lower().startswith(_LAYOUT_STARTS) or _LAYOUT_KEYS.search(head) is not None


def _identity(path: str | os.PathLike) -> tuple[int, int] | None:
    try:
        info = os.stat(path)
    except (OSError, ValueError):
        return None
    return info.st_dev, info.st_ino


def check_output(
    path: str | os.PathLike, option: str, inputs: Iterable[tuple[str, str | os.PathLike | None]] = (), name: str = "a file name"
) -> OutputTarget:
    """Refuse, before any work, a place ``option`` must not write (module docstring).

    ``inputs``: (what, path) of every file the run reads or writes otherwise, for instance
    ``("the model", model_path)``; ``what`` is said in the message. A path of None or ``-`` is skipped.
    ``name``: what to give instead, as messages say it ("a file name ending in .png or .svg")."""
    text = os.fspath(path)
    where = _where(option, text)
    if not text:
        raise OptionError(f"{option}: the path is empty; give a file name")
    if text.endswith(("/", os.sep)):
        raise OptionError(f"{where}: ends with '/', so it names a folder; give {name}")
    if "\x00" in text:
        raise OptionError(f"{where}: a file name cannot hold a NUL character")
    try:
        encoded = os.fsencode(text)
    except UnicodeError:
        raise OptionError(f"{where}: the file system cannot hold this name (it cannot be encoded)") from None
    folder_text = os.path.dirname(text) or "."
    name_max, path_max = _name_limits(folder_text if os.path.isdir(folder_text) else ".")
    longest = max((len(part) for part in encoded.split(b"/")), default=0)
    if longest > name_max:
        raise OptionError(f"{where}: a part of the name is {longest:,} bytes long; the file system holds at most {name_max:,}")
    if len(encoded) > path_max:
        raise OptionError(f"{where}: the path is {len(encoded):,} bytes long; the file system holds at most {path_max:,}")
    try:
        file = Path(os.path.realpath(text))
        info = os.stat(file)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise OptionError(f"{where}: cannot use this path: {exc.strerror or exc}") from None
    if info is not None:
        if stat.S_ISDIR(info.st_mode):
            raise OptionError(f"{where}: is a directory; give {name}")
        if not stat.S_ISREG(info.st_mode):
            raise OptionError(f"{where}: is {_file_kind(info.st_mode)}; qroute writes {option} only to a regular file")
    for what, other in inputs:
        if other is None or os.fspath(other) in ("", "-"):
            continue
        same = (_identity(other) == (info.st_dev, info.st_ino)) if info is not None else None
        if same is None:  # the target does not exist yet: the same name (through links) is the same file
            same = os.path.realpath(os.fspath(other)) == str(file)
        if same:
            raise OptionError(f"{where}: is {what} of this run; choose another file for {option}")
    if info is not None:
        from qroute.model.store.reading import peek_model

        if info.st_size and peek_model(file) is not None:
            raise OptionError(f"{where}: is a qroute model; qroute never replaces a model with {option}'s output, so choose another file")
        if is_layout_file(file):
            raise OptionError(f"{where}: is a layout file; qroute never replaces a layout with {option}'s output, so choose another file")
        if not info.st_mode & 0o222 or not os.access(file, os.W_OK):
            raise OptionError(f"{where}: the file is read-only; make it writable or choose another file")
    folder = file.parent
    if not folder.is_dir():
        raise OptionError(f"{where}: there is no directory {shown(os.path.dirname(text) or '.', PATH_LIMIT)} to write it in")
    if not os.access(folder, os.W_OK | os.X_OK):
        try:
            read_only = os.statvfs(folder).f_flag & os.ST_RDONLY
        except OSError:
            read_only = False
        raise OptionError(
            f"{where}: cannot write in {shown(str(folder), PATH_LIMIT)}: {'read-only file system' if read_only else 'permission denied'}"
        )
    return OutputTarget(option, Path(text), file, info is not None)


def _recheck(target: OutputTarget) -> None:
    """Just before the rename: the file must still be one qroute may replace."""
    where = _where(target.option, str(target.path))
    try:
        info = os.stat(target.file)
    except OSError:
        return
    if not stat.S_ISREG(info.st_mode):
        raise OptionError(
            f"{where}: became {_file_kind(info.st_mode) if not stat.S_ISDIR(info.st_mode) else 'a directory'} while qroute worked; "
            "nothing was written"
        )
    from qroute.model.store.reading import peek_model

    if (info.st_size and peek_model(target.file) is not None) or is_layout_file(target.file):
        raise OptionError(f"{where}: a model or a layout appeared there while qroute worked; nothing was written")


@contextlib.contextmanager
def open_output(target: OutputTarget, text: bool = True, what: str = "the file") -> Iterator[IO]:
    """A stream to write ``target``'s new content to (UTF-8 text with ``\\n`` line ends, or bytes);
    on leaving without an error, the content replaces the file (module docstring)."""
    from qroute.model.location import kept_mode

    file = target.file
    temp = None
    shown_path = shown(str(target.path), PATH_LIMIT)
    try:
        fd, temp = tempfile.mkstemp(dir=str(file.parent), prefix=f".{file.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as raw:
            if text:
                stream = io.TextIOWrapper(raw, encoding="utf-8", newline="", write_through=False)
                try:
                    yield stream
                    stream.flush()
                finally:
                    stream.detach()
            else:
                yield raw
            raw.flush()
            os.fsync(raw.fileno())
        os.chmod(temp, kept_mode(file))
        _recheck(target)
        os.replace(temp, file)
        temp = None
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO):
            raise StorageError(f"cannot write {what} {shown_path}: {reason}") from None
        raise OptionError(f"cannot write {what} {shown_path}: {reason}") from None
    finally:
        if temp is not None:
            try:
                os.unlink(temp)
            except OSError:
                pass
