"""Reading a user's input file without trusting it: regular files only, with a size cap.

A FIFO or a device given as a layout would block forever or stream without end (``/dev/urandom``),
so the file is opened without blocking, checked to be a regular file, and read only up to the cap
(a file that grows while it is read is still cut at the cap).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from qroute.errors import QrouteError

MIB = 1 << 20


def read_text_file(path: str | Path, limit: int, error: type[QrouteError], what: str = "layout file") -> str:
    """The UTF-8 text of ``path``, or ``error`` with a one-line message naming the file.

    Refused: a missing file, a directory, anything that is not a regular file (FIFO, socket,
    device), a file larger than ``limit`` bytes, a file that is not UTF-8."""
    path = Path(path)
    try:
        kind = os.stat(path).st_mode  # before opening: opening a socket fails, a device may have effects
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(kind):
        raise error(f"{path}: is a directory, not a {what}")
    if not stat.S_ISREG(kind):
        raise error(f"{path}: is not a regular file (it is {_kind(kind)}); give a {what}")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{path}: is a directory, not a {what}")
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{path}: is not a regular file (it is {_kind(info.st_mode)}); give a {what}")
        if info.st_size > limit:
            raise error(f"{path}: the {what} is {_size(info.st_size)}, more than the {_size(limit)} qroute reads")
        with os.fdopen(fd, "rb", closefd=True) as stream:
            fd = -1
            data = stream.read(limit + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:
        raise error(f"{path}: the {what} is more than the {_size(limit)} qroute reads")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file (it is not UTF-8)") from None


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a plain file"


def _size(count: int) -> str:
    if count < MIB:
        return f"{count:,} bytes"
    return f"{count / MIB:.1f}".removesuffix(".0") + " MiB"


def read_input(source: str) -> str:
    """The whole text of a file, or of stdin for ``-``, line ends as they are (a quoted CSV field may
    hold a ``\\r`` that universal-newline reading would turn into ``\\n``): pair files, trip logs."""
    import sys

    from qroute.errors import InputError

    if source == "-":
        try:
            stdin = getattr(sys.stdin, "buffer", None)
            return stdin.read().decode("utf-8") if stdin is not None else sys.stdin.read()
        except UnicodeDecodeError:
            raise InputError("stdin: the input is not UTF-8 text") from None
    path = Path(source)
    try:
        if path.exists() and not (path.is_file() or path.is_fifo()):
            raise InputError(f"{source}: not a regular file")
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{source}: is a directory") from None
    except UnicodeDecodeError:
        raise InputError(f"{source}: not UTF-8 text") from None
    except OSError as exc:
        raise InputError(f"{source}: cannot read: {exc.strerror}") from None
