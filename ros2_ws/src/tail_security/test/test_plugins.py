"""Do our PyPI wheels' Fast DDS carry the DDS-Security plugins? (issue 12, item 1: no; this test says so).

Three independent witnesses: the dynamic symbol table of ``libfastrtps.so``
(``nm -D``: a Fast DDS built with ``-DSECURITY=ON`` exports the
``eprosima::fastrtps::rtps::security::`` classes -- ``SecurityManager``,
``PKIDH``, ``Permissions``, ``AESGCMGMAC``), rcl itself (a node created in an
enclave of a valid keystore in Enforce mode), and
:func:`tail_common.security.security_support`, whose one line the bring-ups
print. On a full ROS install with security the same test asserts the
opposite: the plugins are there and the node starts in its enclave.
"""

import shutil
import subprocess
import sys


from tail_common.security import FASTRTPS_NO_SECURITY_MESSAGE, loaded_library_path, security_support
from tail_common.testing import repository_root

_CREATE_NODE = """
import rclpy
rclpy.init(args=["--ros-args", "--enclave", "/tail_rig/plant"])
try:
    rclpy.create_node("plugin_probe")
except Exception as err:
    print("REFUSED", str(err).splitlines()[0][:300])
else:
    print("STARTED")
"""


def _security_symbols(library: str) -> int:
    assert shutil.which("nm") is not None, "nm is not installed: apt-get install binutils"  # (a failure, not a skip)
    listing = subprocess.run(["nm", "-D", "--defined-only", library], capture_output=True, text=True, timeout=60)
    assert listing.returncode == 0 and listing.stdout.count("\n") > 1000, listing.stderr  # (a real table)
    return sum("8security" in line for line in listing.stdout.splitlines())  # (the mangled namespace)


def test_the_pypi_fast_dds_lacks_the_security_plugins_and_rcl_refuses_an_enclave_with_that_reason(
        keystore, ros_env):
    support = security_support()
    fastdds = loaded_library_path("libfastrtps.so")
    assert fastdds is not None
    symbols = _security_symbols(fastdds)
    env = {**ros_env, "ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
           "ROS_SECURITY_KEYSTORE": str(keystore)}
    probe = subprocess.run([sys.executable, "-c", _CREATE_NODE], env=env, capture_output=True, text=True, timeout=60)
    outcome = probe.stdout.strip().splitlines()[-1]
    if support.available:  # (a full ROS install: everything agrees that security works)
        assert symbols > 0 and outcome == "STARTED", (symbols, outcome)
        return
    # These wheels: no security class in Fast DDS, rcl refuses the enclave with rmw's message, and the check says
    # exactly that -- what is missing and how to get it.
    assert support.available is False
    assert symbols == 0
    assert outcome == f"REFUSED error creating node: {FASTRTPS_NO_SECURITY_MESSAGE}", probe.stdout + probe.stderr
    assert f'was built without them ("{FASTRTPS_NO_SECURITY_MESSAGE}")' in support.reason
    assert "lacks builtin.PKI-DH, builtin.Access-Permissions, builtin.AES-GCM-GMAC" in support.reason
    assert "install ROS 2 Jazzy from the ROS apt repository" in support.reason


def test_the_security_demo_says_what_is_missing_here_and_on_a_full_install_shows_the_enclaves_at_work(ros_env):
    demo = repository_root() / "scripts" / "security_demo.py"
    done = subprocess.run([sys.executable, str(demo), "--seconds", "3"], env=ros_env, capture_output=True, text=True,
                          timeout=120)
    if security_support().available:  # (item 1: two enclaves talk, the outsider, stranger and monitor are refused)
        assert done.returncode == 0 and done.stdout.count("\nok ") + done.stdout.startswith("ok ") == 5, done.stdout
        return
    lines = done.stderr.splitlines()
    assert done.returncode == 1 and not done.stdout and len(lines) == 1, done.stderr
    assert lines[0].startswith("security_demo: cannot run here: the DDS-Security plugins are missing: ")
