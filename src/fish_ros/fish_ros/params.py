"""Declare a node's parameters from its component's schema (fish_core.schema), and check changes with it.

    values = declare_schema(node, GMPC)          # a dict by name, checked; ConfigError if a value is bad
    node.add_on_set_parameters_callback(checked_changes(node, GMPC, apply))

The descriptor of each parameter carries the schema's description (with its unit), its range and
read-only flag, so `ros2 param describe` shows what docs/interfaces.md says. A bad value at start-up
(out of range, wrong type, not a choice) is a ConfigError: the node prints `[fatal] ...` and exits 2.
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter

from .ros_node import ConfigError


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


def declare_schema(node, schema):
    """Declare every parameter of `schema` on `node`; return the checked values by name."""
    values = {}
    for param in schema:
        try:
            node.declare_parameter(param.name, _ros_default(param), descriptor(param))
        except (InvalidParameterValueException, InvalidParameterTypeException) as e:
            raise ConfigError(f'parameter {param.name}: {e}') from None
        try:
            value = node.get_parameter(param.name).value
        except ParameterUninitializedException:
            value = []                          # an empty-list default, not given
        values[param.name] = list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else value
    try:
        return schema.check(values)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def checked_changes(node, schema, apply):
    """An on-set-parameters callback: check the changed values of `schema`'s parameters with the schema,
    log each accepted change at INFO with its old and new value, and call apply(changed values by name).
    `apply` may raise ValueError to refuse the change (its message goes back to the caller)."""
    def callback(changes):
        mine = {c.name: c.value for c in changes if c.name in schema}
        if not mine:
            return SetParametersResult(successful=True)
        try:
            checked = schema.check(mine, partial=True)
            old = {n: node.get_parameter(n).value for n in checked}
            apply(checked)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        for name, value in checked.items():
            node.get_logger().info(f'parameter {name}: {old[name]!r} -> {value!r}')
        return SetParametersResult(successful=True)
    return callback
