"""What each node publishes, subscribes to, serves and reports on /diagnostics: the machine-readable
half of docs/interfaces.md (interfaces_doc writes the per-node tables from it).

tests/test_node_interfaces.py starts every node alone on a ROS domain of its own and checks that its
publishers, subscriptions (type, reliability, durability), services and periodic /diagnostics status
are these; the depth is not visible to another process and is the one the node asks for.
Names are as the node writes them: relative (`fish/odom`, in the node's namespace), private
(`~/unplug`) or absolute (`/diagnostics`, `/clock`).
"""

from dataclasses import dataclass

ODOM, PATH, POSE = 'nav_msgs/msg/Odometry', 'nav_msgs/msg/Path', 'geometry_msgs/msg/PoseStamped'
DIAG, CMD, IMAGE = 'diagnostic_msgs/msg/DiagnosticArray', 'std_msgs/msg/Float64MultiArray', 'sensor_msgs/msg/Image'
INITIALPOSE, CLOCK = 'geometry_msgs/msg/PoseWithCovarianceStamped', 'rosgraph_msgs/msg/Clock'
TRIGGER = 'std_srvs/srv/Trigger'
RELIABLE, LATCHED = ('reliable', 'volatile', 10), ('reliable', 'transient_local', 1)


@dataclass(frozen=True)
class Topic:
    name: str
    type: str
    direction: str              # 'pub' or 'sub'
    qos: tuple = RELIABLE       # (reliability, durability, depth)


@dataclass(frozen=True)
class Status:
    """One DiagnosticStatus name of a node: its keys (periodic: the 1 Hz status; the others per event)."""
    name: str
    keys: tuple
    when: str = 'every second (steady clock), idle or not'
    periodic: bool = True


@dataclass(frozen=True)
class Interface:
    topics: tuple
    services: tuple = ()                 # (name, type)
    statuses: tuple = ()
    levels: tuple = ('OK',)              # the periodic status's level while idle and alone
    dynamic: str = ''                    # topics that depend on parameters or on the graph (not checked)


def pub(name, type_, qos=RELIABLE):
    return Topic(name, type_, 'pub', qos)


def sub(name, type_, qos=RELIABLE):
    return Topic(name, type_, 'sub', qos)


DIAGNOSTICS = pub('/diagnostics', DIAG)
CONTROLLER_STATUS = ('steps', 'stopped', 'odometry', 'stale_dropped', 'ahead_rejected', 'rejected', 'last_state_age_ms')
STEP_KEYS = ('step', 'solve_ms', 'on_time_s', 'reference_index', 'state_stamp_ns', 'state_received_ns',
             'predicted_s', 'send_ns', 'step_end_ns')


def controller(name, step_keys, *topics, hold_keys=None, levels=('OK',)):
    statuses = [Status(f'{name}: controller', CONTROLLER_STATUS),
                Status(f'{name}: controller', STEP_KEYS + step_keys, 'after every step', periodic=False),
                Status(f'{name}: controller', ('steps', 'stopped'), 'when it stops commanding (the path end, '
                       'max_steps)', periodic=False)]
    if hold_keys:
        statuses.append(Status(f'{name}: controller', hold_keys, 'when it holds for a placement', periodic=False))
    follows_path = any(t.name == 'fish/path' for t in topics)     # a path follower publishes its reference
    return Interface((pub('fish/coil_cmd', CMD), *((pub('fish/reference', POSE),) if follows_path else ()), DIAGNOSTICS,
                      sub('fish/odom', ODOM), *topics), statuses=tuple(statuses), levels=levels)


BRIDGE_LINK = ('port', 'dry_run', 'connected', 'estop_latched', 'received', 'rejected', 'clamped', 'commands',
               'acked', 'failed', 'stops', 'watchdog_stops', 'retries', 'late_acks', 'stale_acks', 'bad_acks',
               'unknown_acks', 'unexpected_frames', 'rx_errors',
               'not_written', 'connects', 'disconnects', 'last_rtt_ms', 'frame_time_ms', 'watchdog_period_s')
FIRMWARE_COUNTS = ('command_executed', 'command_duplicate', 'command_refused', 'command_ignored', 'stop_executed',
                   'stop_duplicate', 'stop_refused', 'stop_ignored', 'dropped', 'refused', 'corrupted', 'ack_sent',
                   'ack_dropped', 'ack_corrupted', 'write_failed')
TRACKER = ('status', 'source', 'frames', 'published', 'found_in_window', 'found_in_frame', 'lost', 'reacquired',
           'rejected', 'dropped_out_of_order', 'dropped_bad_image', 'dropped_wrong_size', 'images_lost_in_transport',
           'input_rate_hz', 'processing_ms_median', 'last_stamp_ns', 'end_of_stream')

NODES = {
    'fdm_sim_node': Interface(
        (pub('fish/odom', ODOM), pub('fish/ground_truth', ODOM), pub('fish/coil_sent', DIAG), DIAGNOSTICS,
         pub('/clock', CLOCK, ('reliable', 'volatile', 1)), sub('fish/coil_cmd', CMD),
         sub('initialpose', INITIALPOSE)),
        statuses=(Status('fdm_sim_node: simulation', ('model', 'steps', 'sim_time_s', 'wall_contact', 'rejected',
                                                      'wall_contacts', 'non_finite')),
                  Status('fdm_sim_node: simulation', ('model', 'steps', 'sim_time_s', 'wall_contact', 'last_step_s'),
                         'after every step (WARN when it touched a wall); ERROR for each rejected command or '
                         'placement and each step whose state was not finite (no odometry for it)',
                         periodic=False))),
    'path_publisher': Interface(
        (pub('fish/path', PATH, LATCHED), DIAGNOSTICS),
        statuses=(Status('path_publisher: path', ('points', 'source', 'frame_id', 'subscribers')),)),
    'gmpc_node': controller('gmpc_node', ('mode', 'iterations', 'cost', 'initial_cost', 'nearest_index',
                                          'model_error_ratio'),
                            pub('fish/plan', PATH), sub('fish/path', PATH, LATCHED)),
    'ilc_node': controller('ilc_node', ('method',), sub('fish/path', PATH, LATCHED)),
    'excitation_node': controller('excitation_node', ('episode', 'episode_step'),
                                  pub('initialpose', INITIALPOSE), hold_keys=('steps', 'episodes'),
                                  levels=('OK', 'ERROR')),   # ERROR: no odometry for stale_timeout
    'bridge_node': Interface(
        (pub('fish/coil_sent', DIAG), DIAGNOSTICS, sub('fish/coil_cmd', CMD)),
        services=(('fish/estop', TRIGGER), ('fish/estop_release', TRIGGER)),
        statuses=(Status('bridge_node: link', BRIDGE_LINK, 'every diagnostics_period (steady clock) and on each '
                                                           'port change'),
                  Status('bridge_node: command', ('rejected', 'clamped', 'seq', 'attempts'),
                         'ERROR for each rejected or failed command and for an answer from the robot that '
                         'cannot be interpreted, WARN when clamped or acked late',
                         periodic=False))),
    'robot_emulator': Interface(
        (pub('fish/odom', ODOM), pub('fish/ground_truth', ODOM), DIAGNOSTICS),
        services=(('~/unplug', TRIGGER), ('~/replug', TRIGGER)),
        statuses=(Status('robot_emulator: firmware', ('link_path', 'plugged', 'steps') + FIRMWARE_COUNTS),)),
    'camera_emulator': Interface(
        (pub('image_raw', IMAGE, ('reliable', 'volatile', 5)), DIAGNOSTICS, sub('fish/ground_truth', ODOM)),
        services=(('~/occlude', TRIGGER),),
        statuses=(Status('camera_emulator: camera',
                         ('frames', 'skipped', 'hidden', 'rejected', 'render_ms', 'robot_hidden')),)),
    'render_camera': Interface(
        (pub('image_raw', IMAGE, ('reliable', 'volatile', 5)), pub('fish/ground_truth', ODOM), DIAGNOSTICS),
        statuses=(Status('render_camera: camera', ('frames', 'skipped', 'render_ms_median', 'lag_ms', 'fps')),)),
    'tracker_node': Interface(
        (pub('fish/odom', ODOM), DIAGNOSTICS, sub('image_raw', IMAGE, ('reliable', 'volatile', 1))),
        statuses=(Status('tracker_node: tracker', TRACKER, 'every diagnostics_period (steady clock) and on each '
                                                         'change of track status'),),
        levels=('WARN',), dynamic='image_raw only with `source: topic`; its reliability is `image_reliability`'),
    'recorder_node': Interface(
        (DIAGNOSTICS,), statuses=(Status('recorder_node: bag', ('topics', 'messages', 'unrecordable')),),
        dynamic='subscribes to each topic it records once it has a publisher, with the QoS its publishers offer'),
    'player_node': Interface(
        (DIAGNOSTICS,), statuses=(Status('player_node: playback', ('topics', 'published')),),
        dynamic="publishes each topic of the bag with the QoS recorded; `/clock` (depth 10) with `clock: true`"),
    'live_view': Interface(
        (pub('fish/markers', 'visualization_msgs/msg/MarkerArray', LATCHED), DIAGNOSTICS, sub('fish/odom', ODOM),
         sub('fish/path', PATH, LATCHED), sub('fish/reference', POSE), sub('fish/plan', PATH)),
        statuses=(Status('live_view: scene', ('published', 'subscribers', 'rejected')),)),
    'foxglove_relay': Interface(
        (DIAGNOSTICS,), statuses=(Status('foxglove_relay: relay', ('relayed', 'unrelayable', 'messages')),),
        dynamic='subscribes (raw) to each topic of `topics` once it has a publisher, with the QoS they offer'),
}


def resolve(name, node, namespace='/'):
    """The absolute name of a topic or service `name` of `node` in `namespace`."""
    ns = namespace.rstrip('/')
    if name.startswith('/'):
        return name
    if name.startswith('~/'):
        return f'{ns}/{node}/{name[2:]}'
    return f'{ns}/{name}'


def periodic(node):
    """The node's periodic Status."""
    return next(s for s in NODES[node].statuses if s.periodic)
