"""One path-following episode of a graph, the skeleton run_sim.py and run_real.py share: write the
params file, start the graph's processes, watch it with the episode monitor (fish_bringup.monitor),
open the held nodes' gate once the monitor hears the controller, stop the graph in its stop order
and write summary.json, trajectory.csv, trajectory.png and the bag.

The processes start before this script imports rclpy and the monitor, so their start-ups overlap with
its own; a node publishes its first state only once its subscribers (the monitor among them) listen.
"""

import contextlib
import os
import shutil
import sys
import time

import yaml

from fish_core import startup

from .runner import Graph, LaunchError, ros_env, use_env_here


@contextlib.contextmanager
def writing(out):
    """An OSError while writing into --out `out` is the script's [fatal] line (startup.Fatal), not a Traceback."""
    try:
        yield
    except OSError as e:
        raise startup.Fatal(startup.write_error('--out', e.filename or out, e)) from None


def prepare_bag(params, out_dir, storage=None):
    """Point recorder_node at <out_dir>/bag, removing the bag an earlier run left there (only a bag)."""
    from .graphs import put_param
    path = os.path.join(os.path.abspath(out_dir), 'bag')
    if os.path.exists(path):
        names = os.listdir(path) if os.path.isdir(path) else []
        if not all(n == 'metadata.yaml' or n.endswith(('.mcap', '.db3', '.db3-shm', '.db3-wal')) for n in names):
            raise LaunchError(f'{path} exists and is not a bag: move it away')
        shutil.rmtree(path)
    put_param(params, 'recorder_node', 'output', path)
    if storage:
        put_param(params, 'recorder_node', 'storage', storage)
    return path


def bag_counts(path):
    """{topic: message count} of a closed bag (its metadata); {} if it cannot be read."""
    from fish_record.bag import BagError, BagReader
    try:
        with BagReader(path) as bag:
            return {t: i.count for t, i in sorted(bag.topics().items())}
    except BagError as e:
        print(f'warning: {e}', file=sys.stderr)
        return {}


def write_params(params, out_dir):
    """<out_dir>/params.yaml: `params` (keyed by node name) with keys /**/NODE, for any namespace."""
    from .graphs import params_document
    path = os.path.join(os.path.abspath(out_dir), 'params.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump(params_document(params), f, sort_keys=False)
    return path


def open_gate(node, spec, graph, timeout_s):
    """Add the one subscriber each held node waits for (graphs.Hold), once the monitor's own
    subscriptions on the topics the held nodes publish are matched, so the monitor misses none of
    their messages. `node` is the monitor's rclpy node. Returns None, or why the gate did not open."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from fish_ros.matching import matched
    held = spec.held()
    topics = {node.resolve_topic_name(n.hold.topic) for n in held}    # in the monitor's namespace
    mine = [s for s in node.subscriptions if s.topic_name in topics]
    missing = topics - {s.topic_name for s in mine}
    if missing:
        raise LaunchError(f'the episode monitor does not listen on {sorted(missing)}: nothing to hold for')
    deadline = time.monotonic() + timeout_s
    while not matched(mine):
        if graph.dead() or time.monotonic() > deadline:
            return f'timeout waiting for {", ".join(n.name for n in held)} to publish'
        rclpy.spin_once(node, timeout_sec=0.02)
    for n in held:    # same type as the monitor's subscription, or DDS would not match it
        msg_type = next(s.msg_type for s in mine if s.topic_name == node.resolve_topic_name(n.hold.topic))
        node.create_subscription(msg_type, n.hold.topic, lambda _msg: None,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    return None


def run_episode(script, args, spec, params, info, title, out, waits=None, env=None):
    """Run `spec` for one episode with `params` (the complete params-file dict); returns the summary.

    `waits` holds the conditions the graph's `after` names (e.g. 'link'); `info` goes into summary.json.
    The controller is waited for within --timeout as long as it runs: its topics appear once it is ready,
    and a first start compiles its kernels (a minute or more on a loaded machine). --stall-timeout counts
    from then."""
    from .graphs import CONTROLLERS, put_param
    env = env or ros_env(args.install, args.domain_id)
    use_env_here(env)
    # the controller spends the step budget itself, so no command goes out after the episode's last step
    put_param(params, CONTROLLERS[args.controller][1], 'max_steps', args.max_steps)
    with writing(out):
        os.makedirs(out, exist_ok=True)
        bag = prepare_bag(params, out, args.storage) if args.record else None
        params_file = write_params(params, out)
    controller_params = params[CONTROLLERS[args.controller][1]]['ros__parameters']
    t0 = time.monotonic()
    graph = Graph.for_spec(spec, env, os.path.join(out, 'logs'), params_file, args.namespace)
    node = None
    try:
        started = graph.start_spec(spec, waits)
        import rclpy

        from .monitor import EpisodeMonitor, show_exited_logs, wait_for_controller, wait_for_episode, write_outputs
        rclpy.init(args=[])
        node = rclpy.create_node(f'{script.removesuffix(".py")}_monitor', namespace=args.namespace)
        monitor = EpisodeMonitor.for_controller(node, controller_params, args.max_steps)
        monitor.end_reason = started
        if monitor.end_reason is None and wait_for_controller(node, monitor, graph, args.timeout) is None:
            monitor.end_reason = open_gate(node, spec, graph, args.timeout) if spec.held() else None
            if monitor.end_reason is None:
                wait_for_episode(node, monitor, graph, args.timeout, args.stall_timeout)
        show_exited_logs(graph, monitor.end_reason or '')
        graph.stop()
        info = dict(info, domain_id=env.get('ROS_DOMAIN_ID', '0'), namespace=args.namespace or '/',
                    stop_seconds={n.name: round(n.stop_seconds, 3) for n in graph.nodes},
                    exit_codes={n.name: n.proc.returncode for n in graph.nodes})
        if bag:
            info['bag'] = {'path': bag, 'messages': bag_counts(bag)}
        with writing(out):
            return write_outputs(out, monitor, info, time.monotonic() - t0, title)
    finally:
        graph.stop()
        if node is not None:
            node.destroy_node()
            rclpy.try_shutdown()
