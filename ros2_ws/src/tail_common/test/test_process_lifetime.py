"""A process started with the parent-death request ends when its starter is killed (tail_common.process_lifetime)."""

import os
import signal
import subprocess
import sys
import textwrap
import time

from tail_common.process_lifetime import PARENT_PID_ENV, child_environment
from tail_common.testing import process_gone

#: Bound on how long a signalled or exiting process may take to be gone (a bound, not a timing assumption:
#: without the mechanism the child lives ten minutes).
GONE_BOUND_S = 60.0

CHILD = textwrap.dedent("""
    import time
    from tail_common.process_lifetime import exit_with_parent
    exit_with_parent("child")
    print("ready", flush=True)
    try:
        time.sleep(600)
    except KeyboardInterrupt:   # the parent-death signal is SIGINT: the orderly stop of every node
        raise SystemExit(7)
""")

STARTER = textwrap.dedent("""
    import subprocess, sys, time
    from tail_common.process_lifetime import child_environment
    import os
    child = subprocess.Popen([sys.executable, "-c", sys.argv[1]], env=child_environment(os.environ),
                             start_new_session=True)
    print(child.pid, flush=True)
    time.sleep(600)
""")


def test_a_child_ends_with_sigint_when_its_starter_is_killed():
    starter = subprocess.Popen([sys.executable, "-c", STARTER, CHILD], stdout=subprocess.PIPE, text=True,
                               start_new_session=True)
    child_pid = int(starter.stdout.readline())
    assert starter.stdout.readline() == "ready\n"  # (the child made its request while its starter ran)
    try:
        assert not process_gone(child_pid)
        starter.send_signal(signal.SIGKILL)  # (no cleanup of the starter runs)
        starter.wait(timeout=GONE_BOUND_S)
        deadline = time.monotonic() + GONE_BOUND_S
        while not process_gone(child_pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert process_gone(child_pid), "the child outlived its killed starter"
    finally:
        if not process_gone(child_pid):
            os.kill(child_pid, signal.SIGKILL)


def test_a_child_whose_starter_is_already_gone_exits_at_once_and_a_bad_value_is_one_line():
    env = dict(os.environ, **{PARENT_PID_ENV: "1"})  # (init is not this child's parent)
    gone = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                          timeout=GONE_BOUND_S)
    assert gone.returncode == 0
    assert "the process that started this one (1) has ended: exiting" in gone.stderr
    bad = subprocess.run([sys.executable, "-c", CHILD], env=dict(os.environ, **{PARENT_PID_ENV: "abc"}),
                         capture_output=True, text=True, timeout=GONE_BOUND_S)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [f"[child] error: {PARENT_PID_ENV} = 'abc' is not a process id; unset it"]


def test_child_environment_names_this_process_and_keeps_the_rest():
    env = child_environment({"ROS_DOMAIN_ID": "7"})
    assert env == {"ROS_DOMAIN_ID": "7", PARENT_PID_ENV: str(os.getpid())}
