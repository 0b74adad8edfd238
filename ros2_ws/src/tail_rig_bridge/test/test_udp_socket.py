"""The receive buffer the OS grants, and the kernel's count of datagrams dropped on a socket (Linux)."""

import pathlib
import socket
import sys
import time

import pytest

from tail_rig_bridge.udp_socket import RMEM_MAX_SYSCTL, kernel_drops, set_receive_buffer

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_RCVBUF and /proc/net/udp: Linux")


@pytest.fixture
def receiver():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()


def test_a_full_receive_buffer_drops_what_the_kernel_counts(receiver):
    granted, (level, _) = set_receive_buffer(receiver, 4096, "test")
    assert level == "info" and granted == 4096
    assert kernel_drops(receiver) == 0
    n = 1000
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        for i in range(n):  # (nobody reads meanwhile: a stalled receiver)
            sender.sendto(i.to_bytes(4, "little") + bytes(48), receiver.getsockname())
    receiver.setblocking(False)
    received = []
    deadline = time.monotonic() + 5.0  # (a bound on loopback delivery, not a timing assumption)
    while True:
        try:
            received.append(int.from_bytes(receiver.recv(100)[:4], "little"))
            continue
        except BlockingIOError:
            pass
        if len(received) + kernel_drops(receiver) == n or time.monotonic() > deadline:
            break
    drops = kernel_drops(receiver)
    assert 0 < len(received) < n and len(received) + drops == n
    assert received == sorted(received)  # (what was kept is in order: the drops are the buffer's overflow)


def test_the_os_granting_less_than_asked_is_one_warning_naming_the_sysctl(receiver):
    rmem_max = int(pathlib.Path("/proc/sys/net/core/rmem_max").read_text())
    granted, (level, line) = set_receive_buffer(receiver, 2 * rmem_max, "rig_bridge")
    assert granted == rmem_max and level == "warn"
    assert RMEM_MAX_SYSCTL in line and str(2 * rmem_max) in line and "\n" not in line
    granted, (level, line) = set_receive_buffer(receiver, rmem_max // 2, "rig_bridge")
    assert granted == rmem_max // 2 and level == "info"
    assert set_receive_buffer(receiver, 0, "rig_bridge")[1][0] == "info"  # (0: left as it is)


def test_a_socket_not_in_the_table_has_no_drop_count(receiver, tmp_path):
    table = tmp_path / "udp"
    table.write_text("  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout "
                     "inode ref pointer drops\n")
    assert kernel_drops(receiver, str(table)) is None
