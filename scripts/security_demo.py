"""Issue 12, item 1 on a middleware with DDS-Security: two enclaves talk, the unauthorised are refused.

Creates a keystore (tail_keystore's code) in a temporary directory and runs, each in its own process on
this domain (``ROS_DOMAIN_ID``, default 0), for a few seconds:

* ``talker``   in ``/tail_rig/plant``:            publishes ``/right_tail/strain``;
* ``listener`` in ``/tail_rig/right_controller``: subscribes to it -- must receive the samples;
* ``outsider`` with security off:                 subscribes to it -- must receive nothing and see no rig topic;
* ``stranger`` in ``/tail_rig/stranger``, not in the keystore (Enforce): must fail to start;
* ``monitor``  in ``/tail_rig/monitor``:          tries to publish ``/right_tail/command`` -- must be refused.

Prints one line per role and exits 0 when every role behaved as the trust model says, 1 otherwise. On
our PyPI wheels (no security plugins) it prints what is missing and exits 1 without running anything.

Usage: source scripts/env.sh && python scripts/security_demo.py [--seconds 4]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

STRAIN = "/right_tail/strain"
COMMAND = "/right_tail/command"
ENCLAVES = {"talker": "/tail_rig/plant", "listener": "/tail_rig/right_controller", "outsider": None,
            "stranger": "/tail_rig/stranger", "monitor": "/tail_rig/monitor"}


def _child(role: str, seconds: float) -> None:
    """One role's process: print ``RESULT <what happened>`` as its last line."""
    import rclpy
    from sensor_msgs.msg import JointState

    enclave = ENCLAVES[role]
    rclpy.init(args=["--ros-args", "--enclave", enclave] if enclave else None)
    try:
        node = rclpy.create_node(f"demo_{role}")
    except Exception as err:  # (rcl: no such enclave, Enforce)
        print(f"RESULT refused at start: {str(err).splitlines()[0][:160]}")
        return
    received = []
    if role == "talker":
        pub = node.create_publisher(JointState, STRAIN, 10)
        node.create_timer(0.05, lambda: pub.publish(JointState(name=["right_tail"], position=[1.0])))
    elif role in ("listener", "outsider"):
        node.create_subscription(JointState, STRAIN, received.append, 10)
    elif role == "monitor":
        try:
            pub = node.create_publisher(JointState, COMMAND, 10)
            pub.publish(JointState(name=["right_tail"], effort=[3000.0]))
        except Exception as err:  # (access control: the writer is not created)
            print(f"RESULT refused to publish {COMMAND}: {str(err).splitlines()[0][:160]}")
            return
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    if role == "monitor":
        print(f"RESULT published on {COMMAND}")
    else:
        seen = len(node.get_publishers_info_by_topic(STRAIN))
        print(f"RESULT received {len(received)} samples; sees {seen} publishers of {STRAIN}")


def _expected(role: str, result: str) -> bool:
    if role == "listener":
        return result.startswith("received ") and not result.startswith("received 0 ")
    if role == "outsider":  # (discovery is encrypted: it does not even see the talker)
        return result.startswith("received 0 samples; sees 0 publishers")
    if role == "stranger":
        return result.startswith("refused at start")
    if role == "monitor":
        return result.startswith("refused to publish")
    return result.startswith("received 0 samples")  # (the talker subscribes to nothing)


def main(argv=None) -> int:
    """Run the demonstration (module docstring); the exit code says whether it held."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--role", choices=sorted(ENCLAVES), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role:
        _child(args.role, args.seconds)
        return 0
    from tail_common.security import security_support
    from tail_security.keystore import create_keystore

    support = security_support()
    if support.available is False:
        print(f"security_demo: cannot run here: {support.reason}", file=sys.stderr)
        return 1
    domain = int(os.environ.get("ROS_DOMAIN_ID", "") or 0)
    with tempfile.TemporaryDirectory() as tmp:
        keystore = create_keystore(os.path.join(tmp, "keystore"), domain_id=domain)
        secure = {**os.environ, "ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
                  "ROS_SECURITY_KEYSTORE": str(keystore)}
        plain = {k: v for k, v in os.environ.items() if not k.startswith("ROS_SECURITY_")}
        procs = {role: subprocess.Popen([sys.executable, __file__, "--role", role, "--seconds", str(args.seconds)],
                                        env=plain if role == "outsider" else secure, stdout=subprocess.PIPE,
                                        stderr=subprocess.DEVNULL, text=True)
                 for role in ENCLAVES}
        ok = True
        for role, proc in procs.items():
            try:
                out, _ = proc.communicate(timeout=args.seconds + 60)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, _ = proc.communicate()
            lines = [line[len("RESULT "):] for line in out.splitlines() if line.startswith("RESULT ")]
            result = lines[-1] if lines else f"no result (exit code {proc.returncode})"
            good = _expected(role, result)
            ok &= good
            print(f"{'ok ' if good else 'BAD'} {role:9s} {ENCLAVES[role] or '(security off)':28s} {result}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
