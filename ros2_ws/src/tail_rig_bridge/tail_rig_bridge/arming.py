"""Arm the rig through the bridge's ``/rig/arm`` service: the explicit step of a bring-up before a run.

:func:`arm_rig` waits (spinning the given executor) until the service is on the graph, then asks it to
arm until it accepts: the bridge refuses while no target is connected, so a bring-up that starts the
target, the bridge and this step together arms as soon as the target's first sample came in. Every
attempt's answer is returned; the command (``tail_arm_rig``, :mod:`.cli.arm_rig`) logs each one.
"""

from __future__ import annotations

import time
from typing import Callable

from std_srvs.srv import SetBool

from tail_common.topics import ARM_SERVICE

__all__ = ["arm_rig", "RETRY_S"]

#: Wall time between two refused requests (the bridge refuses until its target is connected).
RETRY_S = 0.2


def arm_rig(node, executor, timeout_s: float, log: Callable[[str], None] = print) -> bool:
    """Arm the bridge on ``node``'s domain within ``timeout_s`` of wall time; True once it answered "armed"."""
    client = node.create_client(SetBool, ARM_SERVICE)
    deadline = time.monotonic() + timeout_s
    try:
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                log(f"{ARM_SERVICE} is not on the graph after {timeout_s:g} s: is the bridge running on this domain?")
                return False
            executor.spin_once(timeout_sec=0.1)
        while True:
            future = client.call_async(SetBool.Request(data=True))
            executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(), 0.1))
            if future.done():
                answer = future.result()
                log(f"{ARM_SERVICE}: {'armed' if answer.success else 'refused'} ({answer.message})")
                if answer.success:
                    return True
            if time.monotonic() > deadline:
                log(f"the bridge did not arm within {timeout_s:g} s")
                return False
            end = time.monotonic() + RETRY_S
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
    finally:
        node.destroy_client(client)
