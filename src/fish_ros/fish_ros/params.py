"""Declare a node's parameters from its component's schema (fish_core.schema), and check changes with it.

    values = declare_schema(node, GMPC)          # a dict by name, checked; ConfigError if a value is bad
    node.add_on_set_parameters_callback(checked_changes(node, GMPC, apply, GMPC.part(values)))

The descriptor of each parameter carries the schema's description (with its unit), its range and
read-only flag, so `ros2 param describe` shows what docs/interfaces.md says. A bad value at start-up
(out of range, wrong type, not a choice, an integer for a double) or a name the schema does not have is a
ConfigError, worded from the schema: the node prints `[fatal] ...` and exits 2 (fish_ros.ros_node.run).
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter

from .ros_node import ROS_OWN_PREFIXES, ConfigError, check_params_files_apply


def descriptor(param):
    """The ParameterDescriptor of a schema Param."""
    text = param.description + (f' ({param.unit})' if param.unit else '')
    if param.choices:
        text += f'; one of: {", ".join(param.choices)}'
    d = ParameterDescriptor(description=text, read_only=param.read_only)
    kind = param.kind.rstrip('[]')
    if param.lo is not None and param.hi is not None and not param.kind.endswith('[]'):
        if kind == 'int':
            d.integer_range = [IntegerRange(from_value=int(param.lo), to_value=int(param.hi), step=1)]
        elif kind == 'float':
            d.floating_point_range = [FloatingPointRange(from_value=float(param.lo), to_value=float(param.hi),
                                                         step=0.0)]
    return d


_EMPTY_ARRAYS = {'str[]': Parameter.Type.STRING_ARRAY, 'float[]': Parameter.Type.DOUBLE_ARRAY,
                 'int[]': Parameter.Type.INTEGER_ARRAY, 'bool[]': Parameter.Type.BOOL_ARRAY}


def _ros_default(param):
    if isinstance(param.default, (list, tuple)) and not param.default:
        # rclpy would type an empty list as a byte array: declare the type (unset unless given)
        return _EMPTY_ARRAYS[param.kind]
    if param.kind == 'float[]':
        return [float(v) for v in param.default]
    return list(param.default) if isinstance(param.default, (list, tuple)) else param.default


# what ROS needs of a value of each kind: (a scalar, a list's elements); ROS never takes 1 for a double
_ROS_TYPES = {'bool': ('true or false', 'true or false'), 'int': ('an integer', 'integers'),
              'float': ('a floating-point number (write 1.0, not 1)', 'floating-point numbers (write [1.0, 2.0], '
                        'not [1, 2])'),
              'str': ('a string', 'strings')}


def _override(node, name):
    """The value given for `name` at start-up (-p or a params file), or None."""
    given = getattr(node, '_parameter_overrides', {}).get(name)
    return None if given is None else given.value


def refusal(param, value):
    """Why rclpy refused `value` for `param` at start-up, in the schema's words: the schema's own message
    (range, choices, type), or, for a value the schema would take but ROS types strictly (an integer
    for a double), the type ROS needs."""
    value = list(value) if hasattr(value, 'tolist') or isinstance(value, tuple) else value
    try:
        param.check(value)
    except ValueError as e:
        return f'parameter {e}'
    kind = param.kind
    if kind.endswith('[]'):
        return f'parameter {param.name} must be a list of {_ROS_TYPES[kind[:-2]][1]}, got {value!r}'
    return f'parameter {param.name} must be {_ROS_TYPES[kind][0]}, got {value!r}'


def check_given_names(node, schema):
    """ConfigError when a parameter was given (-p or a params file) that neither `schema` nor rclpy
    declares: rclpy would ignore it, and a typo would leave the default silently in force."""
    given = set(getattr(node, '_parameter_overrides', {}))
    unknown = sorted(n for n in given - set(schema.names()) - set(node._parameters)
                     if not n.startswith(ROS_OWN_PREFIXES))
    if unknown:
        raise ConfigError(f'unknown parameter(s) {", ".join(unknown)} for {node.get_name()} (a params file\'s '
                          f'/** section applies to every node); its parameters: {", ".join(schema.names())}')


def declare_schema(node, schema, complete=True):
    """Declare every parameter of `schema` on `node`; return the checked values by name. With
    complete=True (a node's whole set of parameters in one schema) a given parameter the schema does not
    name is a ConfigError too, and so is a --params-file with no section for this node (checked here, before
    the node builds anything; fish_ros.ros_node.run checks it again for a node without a schema)."""
    check_params_files_apply(node)
    if complete:
        check_given_names(node, schema)
    values = {}
    for param in schema:
        try:
            node.declare_parameter(param.name, _ros_default(param), descriptor(param))
        except (InvalidParameterValueException, InvalidParameterTypeException):
            raise ConfigError(refusal(param, _override(node, param.name))) from None
        try:
            value = node.get_parameter(param.name).value
        except ParameterUninitializedException:
            value = []                          # an empty-list default, not given
        values[param.name] = _plain(value)
    node.add_on_set_parameters_callback(_fixed_clock(node))
    try:
        return schema.check(values)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _fixed_clock(node):
    """Refuse use_sim_time at run time: every node here reads it at start (a params file or -p) and stamps
    or times with that clock from then on; flipped mid-run, bridge_node's fish/coil_sent sent_ns (the step
    boundary the monitor and bag_to_dataset cut by) would jump to a clock that may not run at all."""
    def callback(changes):
        for c in changes:
            if c.name == 'use_sim_time' and c.value != node.get_parameter('use_sim_time').value:
                return SetParametersResult(successful=False, reason=(
                    f'use_sim_time is fixed at start for {node.get_name()} (a params file or -p '
                    'use_sim_time:=...): its clock stamps and times everything it does'))
        return SetParametersResult(successful=True)
    return callback


def _plain(value):
    """A parameter value as the schema takes it: rclpy gives arrays as array('d', ...) or numpy."""
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else value


def checked_changes(node, schema, apply, values):
    """An on-set-parameters callback: check the changed values of `schema`'s parameters once, with the schema
    and its rules on the whole (the first change builds on `values`, its checked Values; each accepted change
    on the last), call apply(the Values after the change) and log each change at INFO with its old and new
    value. `apply` may raise ValueError to refuse the change (its message goes back to the caller)."""
    current = [values]

    def callback(changes):
        mine = {c.name: _plain(c.value) for c in changes if c.name in schema}
        if not mine:
            return SetParametersResult(successful=True)
        try:
            checked = schema.check(mine, base=current[0])
            apply(checked)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        for name in mine:
            node.get_logger().info(f'parameter {name}: {current[0][name]!r} -> {checked[name]!r}')
        current[0] = checked
        return SetParametersResult(successful=True)
    return callback
