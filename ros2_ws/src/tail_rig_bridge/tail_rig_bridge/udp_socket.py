"""The bridge's and the emulated target's UDP sockets: a receive buffer that rides out a stall, and its drops.

Why: a sample datagram the kernel cannot queue -- the socket's receive buffer is full because the
receiving thread has not run for a while (a loaded machine, a stalled process) -- is dropped by the
kernel, silently for the application. On Linux the default buffer (``net.core.rmem_default``, often
208 KiB, which the kernel doubles for its bookkeeping) holds a few hundred datagrams: each costs its
``truesize`` (about 900 bytes for a 52-byte sample on loopback, as test_udp_socket's overflow shows),
i.e. a quarter of a second at 2 kHz. :func:`set_receive_buffer` asks for more and says what the OS
granted; the OS caps a request at ``net.core.rmem_max`` (``getsockopt`` returns twice the value set, and
we report half of it).

:func:`kernel_drops` reads the kernel's own count of datagrams dropped on this socket (the ``drops``
column of ``/proc/net/udp``, found by the socket's inode): the measurement that tells a full receive
buffer (drops here) from loss elsewhere (the network, the target). Linux only; None elsewhere.
"""

from __future__ import annotations

import os
import socket

__all__ = ["set_receive_buffer", "kernel_drops", "RMEM_MAX_SYSCTL"]

#: The sysctl that caps a socket's receive buffer (what an administrator raises).
RMEM_MAX_SYSCTL = "net.core.rmem_max"


def set_receive_buffer(sock: socket.socket, requested_bytes: int, what: str) -> tuple[int, tuple[str, str]]:
    """Ask for ``requested_bytes`` of receive buffer (0: leave the OS default); (granted bytes, (level, line)).

    The line is "info" when granted, "warn" (one line, naming the sysctl and the fix) when the OS
    granted less.
    """
    if requested_bytes > 0:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, requested_bytes)
    granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) // 2  # (Linux reports twice the value set)
    if requested_bytes <= 0:
        return granted, ("info", f"{what}: UDP receive buffer {granted} bytes (the OS default)")
    if granted < requested_bytes:
        return granted, ("warn", f"{what}: UDP receive buffer {granted} bytes granted of {requested_bytes} requested: "
                                 f"a stall of the receiver drops samples sooner (raise it: sysctl -w "
                                 f"{RMEM_MAX_SYSCTL}={requested_bytes})")
    return granted, ("info", f"{what}: UDP receive buffer {granted} bytes (requested {requested_bytes})")


def kernel_drops(sock: socket.socket, table: str = "/proc/net/udp") -> int | None:
    """Datagrams the kernel dropped on ``sock`` (its receive buffer was full); None if not known here."""
    try:
        inode = os.fstat(sock.fileno()).st_ino
        with open(table) as f:
            lines = f.readlines()[1:]
    except (OSError, ValueError):
        return None
    for line in lines:
        fields = line.split()
        # sl local rem st tx:rx tr:when retrnsmt uid timeout inode ref pointer drops
        if len(fields) >= 13 and fields[9] == str(inode):
            return int(fields[12])
    return None
