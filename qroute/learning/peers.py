"""A Dask scheduler's first answer, checked before Dask's client talks to it.

Dask's client reads the scheduler's handshake with no time limit and allocates whatever frame
length the peer announces: a peer that accepts and never answers hangs ``qroute train
--scheduler`` for ever, and one that announces 2^60 bytes ends in numpy's ``MemoryError``. A
scheduler writes its handshake (a small msgpack frame) as soon as it accepts a connection, so
``probe_scheduler`` connects with the standard library, reads that frame within a deadline and a
size cap, and closes; only then is Dask's client started. (Only the first answer is checked: a
peer that passes it and misbehaves later is bounded by Dask's own ``comm.timeouts``.)
"""

from __future__ import annotations

import socket
import struct
import time

from qroute.errors import OptionError, shown

HANDSHAKE_SECONDS = 10.0  # to connect and to read the scheduler's handshake, together
HANDSHAKE_BYTES = 1 << 20  # a scheduler's handshake is a few hundred bytes


def probe_scheduler(address: str, seconds: float | None = None, cap: int | None = None) -> None:
    """Refuse, in one line, a ``tcp://`` address whose peer does not send a Dask handshake within
    ``seconds``, or announces more than ``cap`` bytes. Other schemes (tls, ucx, ws) are left to Dask."""
    from distributed.comm.addressing import parse_address, parse_host_port

    seconds = HANDSHAKE_SECONDS if seconds is None else seconds
    cap = HANDSHAKE_BYTES if cap is None else cap

    try:
        scheme, location = parse_address(address)
        if scheme != "tcp":
            return
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise OptionError(
            f"cannot reach the Dask scheduler at {shown(address)}: {(str(exc).splitlines() or [type(exc).__name__])[0]}"
        ) from None
    where = f"the Dask scheduler at {shown(address)}"
    deadline = time.monotonic() + seconds
    try:
        peer = socket.create_connection((host, port), timeout=seconds)
    except OSError as exc:
        reason = f"no answer within {seconds:g} s" if isinstance(exc, TimeoutError) else exc.strerror or type(exc).__name__
        raise OptionError(f"cannot reach {where}: {reason}") from None
    with peer:
        announced = struct.unpack("<Q", _received(peer, 8, deadline, where, seconds))[0]
        if announced > cap:
            raise OptionError(
                f"{where} announced a first message of {announced:,} bytes, more than the {cap:,} a Dask handshake "
                f"may have: it is not a Dask scheduler, or not one qroute can talk to"
            )
        body = _received(peer, announced, deadline, where, seconds)
        try:
            from distributed.protocol.utils import unpack_frames

            _, buffers = unpack_frames(body, partial=True)
        except Exception:
            raise OptionError(f"{where} answered with something that is not a Dask handshake") from None
        if sum(buffers) > cap:
            raise OptionError(
                f"{where} announced a first message of {sum(buffers) + announced:,} bytes, more than the {cap:,} "
                f"a Dask handshake may have: it is not a Dask scheduler, or not one qroute can talk to"
            )


def _received(peer: socket.socket, count: int, deadline: float, where: str, seconds: float) -> bytes:
    chunks, left = [], count
    while left:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise OptionError(f"{where} accepted the connection but sent no Dask handshake within {seconds:g} s")
        peer.settimeout(remaining)
        try:
            chunk = peer.recv(min(left, 1 << 16))
        except TimeoutError:
            raise OptionError(f"{where} accepted the connection but sent no Dask handshake within {seconds:g} s") from None
        except OSError as exc:
            raise OptionError(f"cannot reach {where}: {exc.strerror or type(exc).__name__}") from None
        if not chunk:
            raise OptionError(f"{where} closed the connection before its Dask handshake")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)
