"""Arm the rig through the bridge's ``/rig/arm`` service: the explicit step of a bring-up before a run.

:func:`arm_rig` waits (spinning the given executor) until the service is on the graph, then asks it to
arm until it accepts: the bridge refuses while no target is connected, so a bring-up that starts the
target, the bridge and this step together arms as soon as the target's first sample came in. Every
attempt's answer is returned; the command (``tail_arm_rig``, :mod:`.cli.arm_rig`) logs each one.

A request whose answer does not come within :data:`ANSWER_WAIT_S` is asked again (arming is idempotent:
"already armed"). Seen on this rig: the bridge refused a request that came before its target, and
rmw could not deliver that answer ("failed to send response (timeout)" in the bridge's log); the step
waited for it until its whole timeout had passed, and the run went on disarmed.
"""

from __future__ import annotations

import time
from typing import Callable

from std_srvs.srv import SetBool

from tail_common.topics import ARM_SERVICE

__all__ = ["arm_rig", "RETRY_S", "ANSWER_WAIT_S"]

#: Wall time between two refused requests (the bridge refuses until its target is connected).
RETRY_S = 0.2
#: Wall time a request waits for its answer before it is asked again (module docstring).
ANSWER_WAIT_S = 2.0


def arm_rig(node, executor, timeout_s: float, log: Callable[[str], None] = print,
            clock: Callable[[], float] = time.monotonic) -> bool:
    """Arm the bridge on ``node``'s domain within ``timeout_s`` of wall time; True once it answered "armed"."""
    client = node.create_client(SetBool, ARM_SERVICE)
    deadline = clock() + timeout_s
    try:
        while not client.service_is_ready():
            if clock() > deadline:
                log(f"{ARM_SERVICE} is not on the graph after {timeout_s:g} s: is the bridge running on this domain?")
                return False
            executor.spin_once(timeout_sec=0.1)
        while True:
            future = client.call_async(SetBool.Request(data=True))
            executor.spin_until_future_complete(future, timeout_sec=max(min(ANSWER_WAIT_S, deadline - clock()), 0.1))
            if future.done():
                answer = future.result()
                log(f"{ARM_SERVICE}: {'armed' if answer.success else 'refused'} ({answer.message})")
                if answer.success:
                    return True
            else:
                client.remove_pending_request(future)  # (its answer was lost: ask again)
                log(f"{ARM_SERVICE}: no answer within {ANSWER_WAIT_S:g} s; asking again")
            if clock() > deadline:
                log(f"the bridge did not arm within {timeout_s:g} s")
                return False
            end = clock() + RETRY_S
            while clock() < end:
                executor.spin_once(timeout_sec=0.05)
    finally:
        node.destroy_client(client)
