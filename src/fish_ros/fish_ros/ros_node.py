"""Shared shell for the nodes: parameter descriptors and a main() that starts and stops cleanly.

With msg_conv, the only fish_core module that imports ROS; the math modules never do.
"""

import os
import re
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


# parameters a node has without declaring them (rclpy's own, and QoS overrides it declares per topic)
ROS_OWN_PREFIXES = ('qos_overrides.',)


def _rcl_text(e):
    """rcl's error text without the C source locations (', at /project/src/rcl/arguments.c:415')."""
    return re.sub(r',? at /\S+:\d+', '', str(e)).replace('failed to initialize rcl: ', '').strip()


def params_sections(data, prefix=''):
    """The node names of a params file's sections, as rcl reads them: each key path down to a mapping with
    ros__parameters, joined with '/' (a nested key is a namespace: fish2: {gmpc_node: ...} is
    /fish2/gmpc_node), and absolute (gmpc_node is /gmpc_node)."""
    names = []
    if not isinstance(data, dict):
        return names
    for key, body in data.items():
        if key == 'ros__parameters':
            continue
        name = (prefix.rstrip('/') + '/' + str(key).strip('/')) if prefix else '/' + str(key).strip('/')
        if isinstance(body, dict) and 'ros__parameters' in body:
            names.append(name)
        names += params_sections(body, name)
    return names


def section_applies(name, fqn):
    """Whether a params-file section `name` (params_sections' form) applies to the node whose fully qualified
    name is `fqn` (/ns/node): rcl's wildcards, a token `*` for exactly one name, `**` for any number (none
    too); /** applies to every node, /**/gmpc_node to gmpc_node in any namespace, /*/gmpc_node to it in a
    namespace of one token."""
    pattern = ''.join('(?:/[^/]+)*' if t == '**' else '/[^/]+' if t == '*' else '/' + re.escape(t)
                      for t in name.strip('/').split('/'))
    return re.fullmatch(pattern, fqn) is not None


def section_forms(fqn):
    """The section names that apply to `fqn`, for a message: /ns/node (node for the root namespace too),
    /**/node, /**."""
    node = fqn.rsplit('/', 1)[-1]
    own = [node, fqn] if fqn.count('/') == 1 else [fqn]
    return ', '.join(own + [f'/**/{node}']) + ' or /**'


# the params files of this process's --params-file arguments (path -> content), read by check_ros_args
_params_files = {}


def check_params_files_apply(node, files=None):
    """ConfigError when a --params-file holds no section that applies to `node` (a typo in its key, a file
    of another node): rcl would start the node on its defaults without a word (use_sim_time among them).
    `files` (path -> content) defaults to those of this process's arguments (run() reads them)."""
    fqn = node.get_fully_qualified_name()
    for path, data in (_params_files if files is None else files).items():
        names = params_sections(data)
        if not any(section_applies(n, fqn) for n in names):
            raise ConfigError(f'--params-file {path}: no section applies to {fqn} (its sections: '
                              f'{", ".join(names) or "none"}); a section for this node is {section_forms(fqn)}')


def check_ros_args(argv):
    """ConfigError for start-up arguments rcl would refuse with a Traceback, or silently ignore:
    a --params-file that is missing, a directory, unreadable or not YAML; a ROS_DOMAIN_ID that is not
    0..232 (Fast DDS would exit with 1); an argument outside --ros-args (a node takes none: parameters
    are `--ros-args -p NAME:=VALUE`). Returns the params files read (path -> content), for
    check_params_files_apply once the node has its name."""
    import yaml
    from rclpy.utilities import remove_ros_args
    tokens = list(argv[1:])
    files = {}
    for i, token in enumerate(tokens):
        if token != '--params-file':
            continue
        if i + 1 >= len(tokens) or tokens[i + 1].startswith('-'):
            raise ConfigError('--params-file needs a file name')
        path = tokens[i + 1]
        if not os.path.exists(path):
            raise ConfigError(f'--params-file {path}: no such file')
        if os.path.isdir(path):
            raise ConfigError(f'--params-file {path}: is a directory, not a YAML file')
        try:
            with open(path, 'rb') as f:
                data = yaml.safe_load(f)
        except OSError as e:
            raise ConfigError(f'--params-file {path}: cannot read it: {e.strerror}') from None
        except (yaml.YAMLError, UnicodeDecodeError) as e:
            raise ConfigError(f'--params-file {path}: not YAML: {" ".join(str(e).split())}') from None
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f'--params-file {path}: not a params file (a mapping of node name to '
                              f'ros__parameters), its top level is a {type(data).__name__}')
        files[path] = data
    from fish_core.startup import MAX_DOMAIN_ID
    domain = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if domain and not (domain.isdigit() and int(domain) <= MAX_DOMAIN_ID):
        raise ConfigError(f'ROS_DOMAIN_ID={domain}: must be an integer from 0 to {MAX_DOMAIN_ID}')
    stray = remove_ros_args(['node'] + tokens)[1:]
    if stray:
        raise ConfigError(f'unexpected argument(s) {" ".join(stray)}: a node takes only ROS arguments '
                          '(--ros-args -p NAME:=VALUE, --params-file FILE, -r FROM:=TO)')
    return files


def check_no_unknown_parameters(node):
    """ConfigError when a parameter was given (-p or a params file) that the node does not declare: a
    typo would otherwise leave the default silently in force (fish_ros.params.declare_schema checks it
    first, before the node builds anything; this is for a node that declares its parameters otherwise)."""
    given = set(getattr(node, '_parameter_overrides', {}))
    unknown = sorted(n for n in given - set(node._parameters) if not n.startswith(ROS_OWN_PREFIXES))
    if unknown:
        raise ConfigError(f'unknown parameter(s) {", ".join(unknown)} for {node.get_name()}; its parameters: '
                          f'{", ".join(sorted(node._parameters))}')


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

    Start-up errors are one `[fatal] ...` line and status 2, never a Traceback: a missing or non-YAML
    --params-file, one that holds no section for this node, an argument outside --ros-args, a --ros-args
    syntax error, an unknown parameter name
    (rclpy would ignore it: a typo would leave the default in force), a parameter rclpy refuses (wrong
    type, out of its descriptor's range: fish_ros.params words it from the schema), a ConfigError of the
    node, and any other exception while the node is being built (FISH_TRACEBACK=1 lets it through).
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
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    stop = threading.Event()
    starting = threading.Event()
    starting.set()

    def on_signal(*_):
        # a first signal stops the node once it is built (so a node's own SIGINT, the player's "done",
        # cannot land in the middle of its constructor); a second one while it is still being built
        # leaves at once
        if stop.is_set() and starting.is_set():
            raise KeyboardInterrupt
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)

    argv = list(args if args is not None else sys.argv)
    node = None
    status = 0
    try:
        _params_files.clear()
        _params_files.update(check_ros_args(argv))
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except ConfigError as e:
        return _leave(fatal(e), exit_now)
    except _rclpy.UnknownROSArgsError as e:
        unknown = ' '.join(re.findall(r"'([^']*)'", str(e))) or str(e)
        return _leave(fatal(f'unknown ROS argument(s) {unknown} (see --ros-args --help)'), exit_now)
    except _rclpy.RCLError as e:             # a --ros-args syntax error, a params file rcl cannot parse
        return _leave(fatal(f'cannot start ROS: {_rcl_text(e)}'), exit_now)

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
        try:
            node = node_factory()
            starting.clear()
            check_params_files_apply(node)
            check_no_unknown_parameters(node)
        except (InvalidParameterValueException, InvalidParameterTypeException) as e:
            raise ConfigError(str(e)) from None
        except (_rclpy.RCLError, _rclpy.InvalidHandle) as e:
            raise ConfigError(f'cannot start: {_rcl_text(e)}') from None
        except (ConfigError, KeyboardInterrupt):
            raise
        except Exception as e:               # noqa: BLE001 -- never a Traceback for a start-up error
            if os.environ.get('FISH_TRACEBACK'):
                raise
            raise ConfigError(f'cannot start: {type(e).__name__}: {e} (FISH_TRACEBACK=1 shows where)') from None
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
        status = fatal(e)
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            status = status or getattr(node, 'exit_status', 0)
            node.destroy_node()
        rclpy.try_shutdown()
    return _leave(status, exit_now)


def fatal(message):
    """Print the one `[fatal] ...` line of a start-up error; the exit status (2)."""
    from fish_core.startup import fatal as fatal_line
    return fatal_line(message)


def _leave(status, exit_now):
    if exit_now:
        # everything is closed and shut down: leave without the interpreter's teardown, which takes 1-2 s
        # once torch and numba are loaded (a graph's stop waits for it); exit_now=False to go on
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status
