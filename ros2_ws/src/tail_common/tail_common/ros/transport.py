"""The rig's middleware settings: how every process of the graph configures Fast DDS before it starts.

Measured on this rig (``benchmarks/lockstep_rtf.py``, the ping-pong rows): rmw_fastrtps publishes
asynchronously by default -- a publish hands the sample to a writer thread, which wakes up and
sends it -- so every hop of the lockstep round trip pays a thread hand-off and a context switch
on a 2-core machine. Synchronous publication sends within the publishing call, which is what a
sample-by-sample loop wants (the publishers' histories are KEEP_LAST, so a slow reader never
blocks a write). The other levers measured made no difference worth a setting (the
shared-memory transport, which Fast DDS already uses between processes on one host, history
depth, best-effort delivery; the data-sharing delivery needs bounded types, and JointState is not
one), see the README's Benchmark section.

:func:`apply_rig_transport` sets these defaults in ``os.environ`` (never overriding a value the
user set) before a process creates its first participant: every executable's ``main``
(:func:`tail_common.ros.node_main.run_node`, the recorder's own main) and the in-process graph
call it. ``TAIL_TRANSPORT=default`` leaves the middleware's own defaults (what the benchmark
compares against).
"""

from __future__ import annotations

import os
from typing import MutableMapping

__all__ = ["RIG_TRANSPORT", "apply_rig_transport", "rig_transport_enabled"]

#: Environment defaults of every rig process (rmw_fastrtps reads them when a participant is created).
RIG_TRANSPORT = {"RMW_FASTRTPS_PUBLICATION_MODE": "SYNCHRONOUS"}


def rig_transport_enabled(env: MutableMapping[str, str] | None = None) -> bool:
    """False when ``TAIL_TRANSPORT=default`` asks for the middleware's own defaults."""
    env = os.environ if env is None else env
    return env.get("TAIL_TRANSPORT", "rig") != "default"


def apply_rig_transport(env: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Put :data:`RIG_TRANSPORT` into ``env`` (default ``os.environ``) where unset; returns what is in force."""
    env = os.environ if env is None else env
    if rig_transport_enabled(env):
        for key, value in RIG_TRANSPORT.items():
            env.setdefault(key, value)
    return {key: env[key] for key in RIG_TRANSPORT if key in env}
