"""The standard ``main()`` of every executable, the executor and the spin (after ros2/demo_nodes_py)."""

from __future__ import annotations

import sys
import time
from typing import Callable

__all__ = ["run_node", "make_executor", "spin_until_shutdown", "wait_for_delivery", "check_parameter_files",
           "freeze_startup_objects", "DELIVERY_WAIT_S"]


def make_executor(context=None):
    """The executor every process of the graph uses.

    rclpy's C++ ``EventsExecutor`` (``rclpy.experimental``): on this rig it
    carries 3-5x the messages per second of the ``SingleThreadedExecutor``,
    whose wait-set rebuild per callback dominates a lockstep loop (measured by
    ``benchmarks/lockstep_rtf.py``). It supports no guard conditions, and its
    ``spin()`` ignores Ctrl-C in this rclpy release, so nodes use neither and
    processes spin with :func:`spin_until_shutdown`. ``TAIL_EXECUTOR=single``
    selects the standard executor instead.
    """
    import os

    import rclpy

    if os.environ.get("TAIL_EXECUTOR", "events") == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context or rclpy.get_default_context())


def freeze_startup_objects() -> None:
    """Move every object alive after start-up out of the garbage collector's reach (``gc.freeze``).

    A node's imports (numpy, scipy, rclpy, the message classes) leave a few hundred thousand
    tracked objects; every full collection the per-sample allocations trigger walks all of them
    (a pause of milliseconds inside a 0.5 ms sample period). Frozen, they are never scanned again;
    the collector keeps running for what the loop itself allocates.
    """
    import gc

    gc.collect()
    gc.freeze()


#: How long a process that ends its own run waits for its reliable subscribers to acknowledge the
#: samples still in flight before it destroys its publishers (seconds).
DELIVERY_WAIT_S = 5.0

#: How long an exception in the spin may wait for a signal's shutdown of the context to show (seconds).
SIGNAL_SHUTDOWN_GRACE_S = 2.0


def wait_for_delivery(node, timeout_s: float = DELIVERY_WAIT_S) -> bool:
    """Block until every reliable publisher of ``node`` has its samples acknowledged, or ``timeout_s``.

    Reliable delivery repairs a lost or dropped UDP packet from the writer's
    history once the reader asks for it (heartbeat / negative acknowledgement),
    so a process that exits as soon as it published its last sample can take
    the tail of the run with it: a subscriber the lockstep does
    not wait for (a bag recorder, a test's collector) then misses the last few
    milliseconds. Returns False when some subscriber did not acknowledge in time.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    delivered = True
    for publisher in list(node.publishers):
        left = max(deadline - time.monotonic(), 0.0)
        delivered = publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and delivered
    return delivered


def _shutdown_requested(context=None, grace_s: float = SIGNAL_SHUTDOWN_GRACE_S) -> bool:
    """True when the context is (or within ``grace_s`` becomes) shut down, i.e. a signal ended the spin.

    On SIGINT / SIGTERM rclpy shuts the context down (and SIGINT raises
    KeyboardInterrupt); raised inside a call the C++ executor makes into
    Python, the interrupt comes out as pybind11's RuntimeError "Unable to
    convert call argument", once (a CI run) a moment before ``rclpy.ok()``
    turned False.
    """
    import rclpy

    deadline = time.monotonic() + grace_s
    while rclpy.ok(context=context):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def spin_until_shutdown(executor, context=None, until: Callable[[], bool] | None = None) -> None:
    """Spin in slices of ``SPIN_SLICE_S`` until the context shuts down (Ctrl-C, SIGTERM) or ``until()``.

    Each slice serves every event that comes in it inside the executor (``spin_until_future_complete``
    on a future that never completes), instead of one ``spin_once`` -- and one round of this Python
    loop, the context check and ``until()`` -- per message. The price: ``until()`` and a shutdown are
    seen within a slice.
    """
    import rclpy
    from rclpy.task import Future

    never = Future()
    while rclpy.ok(context=context) and not (until is not None and until()):
        executor.spin_until_future_complete(never, timeout_sec=SPIN_SLICE_S)


#: Longest wall time between two checks of the context and ``until()`` in :func:`spin_until_shutdown`.
SPIN_SLICE_S = 0.1


def check_parameter_files(argv) -> None:
    """Check every ``--params-file`` of ``--ros-args`` as rcl will read it; one-line ConfigError otherwise.

    rcl's own refusal of a missing, non-UTF-8 or malformed file is an
    ``RCLError`` with a multi-line message (and its own log lines); this names
    the file and the problem first. A file must hold a mapping of node names
    to ``ros__parameters`` mappings whose values are scalars or lists of one
    scalar type.
    """
    from collections.abc import Mapping

    from ..errors import ConfigError
    from ..files import load_yaml_file
    from ..ros_arguments import ros_argument_values

    for _, path in ros_argument_values(argv, ("--params-file",)):
        if path is None:
            raise ConfigError("--params-file needs a file name")
        doc = load_yaml_file(path, "parameter file")
        if not isinstance(doc, Mapping) or not doc:
            raise ConfigError(f"parameter file {path} must map node names to ros__parameters")
        for node_name, body in doc.items():
            if not isinstance(body, Mapping) or not isinstance(body.get("ros__parameters"), Mapping):
                raise ConfigError(f"parameter file {path}: {node_name!r} must hold a ros__parameters mapping")
            _check_parameter_values(body["ros__parameters"], path, "")


def _check_parameter_values(mapping, path: str, prefix: str) -> None:
    from collections.abc import Mapping

    from ..errors import ConfigError

    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _check_parameter_values(value, path, f"{name}.")
        elif isinstance(value, list):
            kinds = {type(v) for v in value}
            if not value or len(kinds) != 1 or not kinds <= {bool, int, float, str}:
                raise ConfigError(f"parameter file {path}: {name} = {value!r:.80} must be a non-empty list of one type "
                                  "(numbers, strings or booleans)")
        elif value is None or not isinstance(value, (bool, int, float, str)):
            raise ConfigError(f"parameter file {path}: {name} = {value!r:.80} must be a number, string, boolean or "
                              "list")


def run_node(name: str, factory: Callable, args=None, exit_code: Callable | None = None) -> int:
    """Standard ``main()`` of every executable (after ros2/demo_nodes_py).

    Initialises rclpy, builds the node with ``factory()``, spins until
    shutdown (or until ``exit_code(node)`` returns a code; the node then
    first waits, :func:`wait_for_delivery`, until its reliable subscribers
    hold everything it published), and always destroys the node and shuts down. Ctrl-C and SIGTERM end quietly with exit
    code 0; a configuration error prints one line and exits with 2 -- also one a callback meets later (the
    node stores it in ``fatal_error`` instead of raising it inside the executor, which would print a
    traceback).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from ..errors import ConfigError
    from ..process_lifetime import exit_with_parent
    from ..security import check_process_security
    from .transport import apply_rig_transport

    exit_with_parent(name)
    try:  # (a bad keystore or enclave: one line here, not rcl's error from inside the node's creation)
        check_parameter_files(sys.argv if args is None else args)
        warning = check_process_security(sys.argv if args is None else args)
        apply_rig_transport()
        if warning:
            print(f"[{name}] warning: {warning}", file=sys.stderr)
        rclpy.init(args=args)
    except ConfigError as err:
        print(f"[{name}] error: {err}", file=sys.stderr)
        return 2
    except Exception as err:  # rclpy's RCLError for command-line arguments rcl refuses
        print(f"[{name}] error: the ROS arguments were refused: {str(err).splitlines()[0][:300]}", file=sys.stderr)
        return 2
    node = None
    executor = None
    code = [0]
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        freeze_startup_objects()

        def finished() -> bool:
            fatal = getattr(node, "fatal_error", None)
            if fatal is not None:  # a configuration error met in a callback (e.g. the rig's description)
                raise fatal
            if exit_code is None:
                return False
            result = exit_code(node)
            if result is not None:
                code[0] = int(result)
            return result is not None

        spin_until_shutdown(executor, until=finished)
        if rclpy.ok() and not wait_for_delivery(node):
            node.get_logger().warn(
                f"exiting with samples some subscriber did not acknowledge within {DELIVERY_WAIT_S:g} s")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as err:
        print(f"[{name}] error: {err}", file=sys.stderr)
        code[0] = 2
    except Exception:
        # A signal shuts the context down between two calls of a running callback, whose next
        # publish then fails, or interrupts a callback inside the executor: that is the requested
        # shutdown, not an error.
        if not _shutdown_requested():
            raise
    finally:
        try:
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
        except Exception:
            # The same race at teardown (a full test run once saw "publisher's context is invalid" here).
            if not _shutdown_requested():
                raise
        rclpy.try_shutdown()
    return code[0]
