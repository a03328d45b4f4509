"""The graphs, as data: which nodes (package, executable), in which order they start, what a node
waits for, and the order they stop in. ROS-free; fish_bringup.runner.Graph runs them, and the
parameters come from the installed params files (paths.params_file) plus the scripts' options.

Start: the nodes start in the listed order, each at once unless `after` names a condition the
script waits for first (e.g. 'link': the emulated robot's pty exists). Nodes that depend on nothing
are listed first, so their start-ups overlap. A node with a `hold` starts at once but publishes its
first state only once the condition holds: its `param` (a subscriber count) is raised by one, and
the script adds that one subscriber when the condition is met (sim: the simulation holds the start
state until the episode monitor hears the controller, so no step is missed and no start-up waits
for another).

Stop: the groups of stop_order one after the other (the controller first, then the bridge, so the
bridge's shutdown stop still reaches the robot), then every node not named, together, and the
recorder last, so it misses nothing.
"""

from dataclasses import dataclass

CONTROLLERS = {'gmpc': ('fish_gmpc', 'gmpc_node'), 'ilc': ('fish_ilc', 'ilc_node')}
RECORDER = 'recorder_node'


@dataclass(frozen=True)
class Hold:
    """Start at once, but hold the first output until `until` holds: `param` (a subscriber count on
    `topic`) gets one more, which the script subscribes when the condition is met."""
    until: str
    param: str = 'min_subscribers'
    topic: str = 'fish/odom'


@dataclass(frozen=True)
class NodeSpec:
    package: str
    executable: str
    after: str = ''          # a condition to wait for before this node starts ('' = none)
    hold: Hold = None

    @property
    def name(self):
        """The node's name: its params-file key and its log file's name."""
        return self.executable


@dataclass(frozen=True)
class GraphSpec:
    name: str
    nodes: tuple             # NodeSpec, in start order
    stop_order: tuple = ()   # groups of node names, stopped one group after the other
    stop_last: tuple = (RECORDER,)

    def names(self):
        return [n.name for n in self.nodes]

    def node(self, name):
        return next(n for n in self.nodes if n.name == name)

    def held(self):
        return [n for n in self.nodes if n.hold]


def _recorder(record):
    return (NodeSpec('fish_record', RECORDER),) if record else ()


def sim_graph(controller='gmpc', record=True):
    """path_publisher, the controller and fdm_sim_node (the robot and its tracker); the simulation
    holds its start state until the monitor hears the controller."""
    package, executable = CONTROLLERS[controller]
    return GraphSpec('sim', _recorder(record) + (
        NodeSpec('fish_gmpc', 'path_publisher'),
        NodeSpec(package, executable),
        NodeSpec('fish_fdm_sim', 'fdm_sim_node', hold=Hold('controller'))),
        stop_order=((executable,),))


def lab_graph(controller='gmpc', emulate=False, record=True):
    """tracker_node -> controller -> bridge_node, with path_publisher; emulated: robot_emulator (the
    firmware on a pty, which the bridge opens once it exists, as it would a dongle) and
    camera_emulator (image_raw for the tracker). The camera streams from the start, so the controller
    holds its first command until the monitor hears it and the bridge (no report of a step is missed)."""
    package, executable = CONTROLLERS[controller]
    emulators = (NodeSpec('fish_emulation', 'robot_emulator'),
                 NodeSpec('fish_emulation', 'camera_emulator')) if emulate else ()
    return GraphSpec('emulated' if emulate else 'lab', _recorder(record) + emulators + (
        NodeSpec('fish_tracker', 'tracker_node'),
        NodeSpec('fish_gmpc', 'path_publisher'),
        NodeSpec(package, executable, hold=Hold('controller', 'min_command_subscribers', 'fish/coil_cmd')),
        NodeSpec('fish_bridge', 'bridge_node', after='link' if emulate else '')),
        stop_order=((executable,), ('bridge_node',)))


def collect_graph():
    """Data collection (Sec. 4.1): excitation_node drives fdm_sim_node on the plant; all recorded."""
    return GraphSpec('collect', _recorder(True) + (
        NodeSpec('fish_record', 'excitation_node'),
        NodeSpec('fish_fdm_sim', 'fdm_sim_node')),
        stop_order=(('excitation_node',),))


ANY_NAMESPACE = '/**/'     # rcl YAML: a key '/**/NAME' applies to the node NAME in any namespace


def node_key(name):
    """The params-file key of node `name` that applies under any namespace (`-r __ns:=/fish2`)."""
    return name if name.startswith('/') else ANY_NAMESPACE + name


def node_of(key):
    """The node name a params-file key applies to: 'gmpc_node', '/gmpc_node' and '/**/gmpc_node' all
    name gmpc_node ('/**', every node, stays as it is). A key for one namespace ('/fish2/gmpc_node')
    is refused: the start scripts place the whole graph with --namespace instead."""
    if key == '/**':
        return key
    name = key[len(ANY_NAMESPACE):] if key.startswith(ANY_NAMESPACE) else key.lstrip('/')
    if not name or '/' in name or '*' in name:
        raise ValueError(f'params key {key!r}: name a node (gmpc_node or /**/gmpc_node), not a namespace '
                         '(give the start script --namespace)')
    return name


def load_params(path):
    """A params file as a dict keyed by node name ({node: {'ros__parameters': {...}}}), whichever key
    form it uses (see node_of)."""
    import yaml
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    out = {}
    for key, body in data.items():
        put_params(out, node_of(key), (body or {}).get('ros__parameters') or {})
    return out


def params_document(params):
    """The dict keyed by node name as a params file's content: each key '/**/NAME', so the file applies
    under any namespace."""
    return {node_key(k): v for k, v in params.items()}


def put_params(params, node, values):
    params.setdefault(node, {}).setdefault('ros__parameters', {}).update(values)


def put_param(params, node, name, value):
    """Set one parameter in a params dict keyed by node name ({node: {'ros__parameters': {...}}})."""
    put_params(params, node, {name: value})


def graph_params(spec, params, sets=()):
    """The params dict for `spec`: `params` with the --set overrides (node, name, value), only the
    graph's nodes (and '/**', if given), and each held node's subscriber count raised by one (the
    script's gate). Keyed by node name; params_document() gives the file's keys."""
    out = {}
    for k, v in params.items():
        put_params(out, node_of(k), v.get('ros__parameters', {}))
    for node, name, value in sets:
        put_param(out, node, name, value)
    for n in spec.held():
        current = out.get(n.name, {}).get('ros__parameters', {}).get(n.hold.param)
        if current is None:
            raise ValueError(f'{n.name} holds its start: its params need {n.hold.param} (its other subscribers)')
        put_param(out, n.name, n.hold.param, int(current) + 1)
    return {k: out[k] for k in ['/**'] + spec.names() if k in out}
