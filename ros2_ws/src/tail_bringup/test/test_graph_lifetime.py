"""A process graph whose tool is killed (SIGKILL: no clean-up runs) does not outlive it.

Found on this rig: benchmark runs ended by ``timeout`` left their plants and controllers running on
their ROS domain (tail_common.process_lifetime). Every process of the graph -- plant, generator,
controllers, recorder -- must end by itself once the tool that started it is gone.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

from tail_common.testing import process_gone

#: Bound on how long the orphaned processes may take to end (not a timing assumption: without the
#: parent-death signal they would run the whole 600 s of rig time).
GONE_BOUND_S = 60.0

TOOL = textwrap.dedent("""
    import os, sys, tempfile, time
    from tail_bringup.graph import ProcessGraph
    from tail_bringup.graph_spec import GraphSpec
    from tail_bringup.recorded_run import start_recorder_process
    spec = GraphSpec.from_parameters({"duration_s": 600.0}, {"amplitude_g": 1.0, "frequency_hz": 18.0},
                                     {"right": {"law": "zero"}, "left": {"law": "zero"}})
    graph = ProcessGraph(spec, env=os.environ)
    recorder = start_recorder_process({"output": os.path.join(tempfile.mkdtemp(), "bag")}, os.environ)
    print(" ".join(str(p.pid) for p in [*graph.processes.values(), recorder]), flush=True)
    time.sleep(600)
""")


def test_every_process_of_a_killed_tools_graph_ends(ros_env):
    tool = subprocess.Popen([sys.executable, "-c", TOOL], env=ros_env, stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    pids = [int(p) for p in tool.stdout.readline().split()]
    assert len(pids) == 5, pids  # plant, generator, two controllers, recorder
    try:
        tool.send_signal(signal.SIGKILL)
        tool.wait(timeout=GONE_BOUND_S)
        deadline = time.monotonic() + GONE_BOUND_S
        while not all(process_gone(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [p for p in pids if not process_gone(p)] == [], "processes outlived the tool that started them"
    finally:
        for pid in pids:
            if not process_gone(pid):
                os.kill(pid, signal.SIGKILL)
