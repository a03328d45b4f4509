"""Shared shell for the nodes: parameter descriptors and a main() that starts and stops cleanly.

With msg_conv, the only fish_core module that imports ROS; the math modules never do.
"""

import os
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from .msg_conv import diagnostic_status, ns_to_stamp

# the QoS of the graph's topics (docs/interfaces.md): reliable, volatile, depth 10; latched (fish/path, fish/markers)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ConfigError(ValueError):
    """A parameter value the node cannot start with; main() logs it and exits with status 2."""


def descriptor(description, lo=None, hi=None, read_only=False, integer=False):
    """ParameterDescriptor with an optional inclusive range (floating point unless integer=True)."""
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None and hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def declare(node, name, default, description, lo=None, hi=None, read_only=False):
    """Declare a parameter and return its value (ranges are enforced by rclpy on set)."""
    integer = isinstance(default, int) and not isinstance(default, bool)
    node.declare_parameter(name, default, descriptor(description, lo, hi, read_only, integer))
    return node.get_parameter(name).value


def diagnostic_array(stamp_ns, name, hardware_id, level, message, values):
    """A DiagnosticArray of one status; level 'OK', 'WARN' or 'ERROR' (the cores' words) or a DiagnosticStatus
    level, values a dict (rendered with str)."""
    arr = DiagnosticArray()
    arr.header.stamp = ns_to_stamp(stamp_ns)
    arr.status = [diagnostic_status(name, hardware_id, getattr(DiagnosticStatus, level) if isinstance(level, str)
                                    else level, message, values)]
    return arr


def run(node_factory, args=None, multithreaded=False, exit_now=True):
    """rclpy.init, build the node, spin until SIGINT/SIGTERM, then close, destroy and shut down.

    The signals are handled here rather than by rclpy, so the context is still up when the node's
    close() runs: a node can still publish on the way out (the bridge's final stop, for one). The
    executor spins on a thread of its own; the main thread only waits for a signal. The spin thread
    itself notices the stop and leaves, and only then is the executor shut down: rclpy's
    Executor.shutdown() from another thread destroys the executor's guard condition while a
    callback may still be about to trigger it (InvalidHandle, "destruction was requested").
    Returns the process exit status: 2 for a ConfigError, else the node's `exit_status` if it has one
    (e.g. 1 for a source that failed), else 0.
    """
    import signal
    import threading
    import time

    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    # every node runs at least two threads (the executor's, and a worker, renderer or serial link):
    # hand the GIL over every 1 ms instead of 5, so a message waits at most ~1 ms for it
    sys.setswitchinterval(0.001)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0

    def spin(executor):
        try:
            while not stop.is_set() and executor.context.ok():
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        finally:
            stop.set()   # the context shut down on its own: leave too

    def wait_for_callbacks(executor, timeout_s):
        # a MultiThreadedExecutor's callbacks run on its pool after spin_once returned
        deadline = time.monotonic() + timeout_s
        while any(not f.done() for f in getattr(executor, '_futures', ())) and time.monotonic() < deadline:
            time.sleep(0.01)

    try:
        node = node_factory()
        executor = MultiThreadedExecutor(num_threads=4) if multithreaded else SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=spin, args=(executor,), name='spin', daemon=True)
        spinner.start()
        while not stop.wait(0.5):
            pass
        spinner.join(timeout=5.0)
        wait_for_callbacks(executor, 5.0)
        executor.shutdown(timeout_sec=5.0)
    except KeyboardInterrupt:
        pass
    except ConfigError as e:
        print(f'[fatal] {e}', file=sys.stderr, flush=True)
        status = 2
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            status = status or getattr(node, 'exit_status', 0)
            node.destroy_node()
        rclpy.try_shutdown()
    if exit_now:
        # everything is closed and shut down: leave without the interpreter's teardown, which takes 1-2 s
        # once torch and numba are loaded (a graph's stop waits for it); exit_now=False to go on
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status
