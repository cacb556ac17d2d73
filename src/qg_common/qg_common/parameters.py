"""A node's ROS parameters declared from one table, and checked the same way at start and live.

Each node module holds a tuple of :class:`ParameterSpec` (name, default, description, range,
choices, read-only). :class:`ParameterTable` declares them with full descriptors (so
``ros2 param describe`` shows type, range and choices), checks a value given on the command
line (``-p``, ``--params-file``) before the node uses it (a bad one is a
:class:`~qg_common.errors.NodeConfigError`: ``error: parameter ...`` and exit code 2), and checks
every later set in the node's set-parameters callback (:meth:`ParameterTable.reason`).

The type of a parameter is that of its default. A double parameter also takes an integer, the
way a person types it (``ros2 param set /controller step_injection.to_negative.tau_s 1``,
``-p following_error_limit_m:=0``): the value is converted to a float before rclpy checks it,
so the parameter stays a statically typed double with its range, and an integer out of the
range is refused *for its range* (rclpy's reason: ``Parameter NAME out of range Min: .., Max:
.., value: ..``), not for its type. How: at start the value is read through a dynamically
typed probe declaration (rclpy would refuse an integer override of a double before anyone
sees it), checked, converted, and the parameter declared for good with that value; live sets
go through :meth:`ParameterTable.coerce`, which the node registers as its (single)
pre-set-parameters callback, the hook rclpy runs before its own type and range checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from .errors import NodeConfigError

if TYPE_CHECKING:  # a node's ROS-free core holds its table without importing rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter

__all__ = ['AUTOSTART', 'ParameterSpec', 'ParameterTable', 'SCENARIO_FILE', 'reference_table']

ParameterValue = Union[bool, int, float, str, Tuple[str, ...]]

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          tuple: ParameterType.PARAMETER_STRING_ARRAY}
_WHAT = {ParameterType.PARAMETER_BOOL: 'a boolean (true or false)',
         ParameterType.PARAMETER_INTEGER: 'an integer',
         ParameterType.PARAMETER_DOUBLE: 'a number',
         ParameterType.PARAMETER_STRING: 'a string',
         ParameterType.PARAMETER_STRING_ARRAY: 'a list of strings'}


@dataclass(frozen=True)
class ParameterSpec:
    """One ROS parameter: its type is that of ``default`` (a tuple of str: a string array).

    ``float_range`` / ``integer_range``: inclusive (from, to) for a double / an integer;
    ``choices``: the strings allowed; ``read_only``: only settable at start.
    """

    name: str
    default: ParameterValue
    description: str
    read_only: bool = False
    float_range: Optional[Tuple[float, float]] = None
    integer_range: Optional[Tuple[int, int]] = None
    choices: Optional[Tuple[str, ...]] = None

    def __post_init__(self) -> None:
        if type(self.default) not in _TYPES or (
                isinstance(self.default, tuple) and not all(isinstance(v, str) for v in self.default)):
            raise TypeError(f'parameter {self.name}: default of unsupported type '
                            f'{type(self.default).__name__} (bool, int, float, str, tuple of str)')
        if self.float_range is not None and self.type != ParameterType.PARAMETER_DOUBLE:
            raise TypeError(f'parameter {self.name}: float_range on a non-double parameter')
        if self.integer_range is not None and self.type != ParameterType.PARAMETER_INTEGER:
            raise TypeError(f'parameter {self.name}: integer_range on a non-integer parameter')
        if self.choices is not None and self.type != ParameterType.PARAMETER_STRING:
            raise TypeError(f'parameter {self.name}: choices on a non-string parameter')

    @property
    def type(self) -> int:
        """The rcl_interfaces ParameterType of the parameter."""
        return _TYPES[type(self.default)]

    @property
    def bounds(self) -> Optional[Tuple[Union[int, float], Union[int, float]]]:
        """The inclusive (from, to) of a double or an integer parameter, or None."""
        return self.float_range if self.float_range is not None else self.integer_range

    def descriptor(self) -> ParameterDescriptor:
        """The descriptor rclpy enforces and ``ros2 param describe`` shows."""
        descriptor = ParameterDescriptor(type=self.type, description=self.description,
                                         read_only=self.read_only)
        if self.float_range is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.float_range[0]), to_value=float(self.float_range[1]))]
        if self.integer_range is not None:
            descriptor.integer_range = [IntegerRange(
                from_value=self.integer_range[0], to_value=self.integer_range[1], step=1)]
        if self.choices is not None:
            descriptor.additional_constraints = 'one of: ' + ', '.join(self.choices)
        return descriptor

    def coerce(self, value: Any) -> Any:
        """``value`` as this parameter holds it: an integer for a double becomes a float."""
        if self.type == ParameterType.PARAMETER_DOUBLE and _is_integer(value):
            return float(value)
        if self.type == ParameterType.PARAMETER_STRING_ARRAY and isinstance(value, list):
            return tuple(value)
        return value

    def validate(self, value: Any) -> Optional[str]:
        """None when ``value`` (after :meth:`coerce`) is good, else one line: why not."""
        value = self.coerce(value)
        if not self._has_type(value):
            return f'{self.name} must be {_WHAT[self.type]}, got {value!r}'
        if self.type == ParameterType.PARAMETER_DOUBLE and not math.isfinite(value):
            return f'{self.name} must be finite, got {value!r}'
        bounds = self.bounds
        if bounds is not None and not bounds[0] <= value <= bounds[1]:
            return (f'{self.name} must be within [{_number(bounds[0])}, {_number(bounds[1])}], '
                    f'got {value!r}')
        if self.choices is not None and value not in self.choices:
            return f'{self.name} must be one of {", ".join(self.choices)}, got "{value}"'
        return None

    def _has_type(self, value: Any) -> bool:
        if self.type == ParameterType.PARAMETER_BOOL:
            return isinstance(value, bool)
        if self.type == ParameterType.PARAMETER_INTEGER:
            return _is_integer(value)
        if self.type == ParameterType.PARAMETER_DOUBLE:
            return isinstance(value, float)
        if self.type == ParameterType.PARAMETER_STRING:
            return isinstance(value, str)
        return isinstance(value, tuple) and all(isinstance(v, str) for v in value)


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value: Union[int, float]) -> str:
    return str(value) if isinstance(value, int) else f'{value:g}'


class ParameterTable:
    """The parameters of one node, by name; declares them and checks values against them.

    A node with parameters settable live registers :meth:`coerce` (pre-set) and calls
    :meth:`reason` from its set-parameters callback; a node whose parameters are all
    read-only needs neither (rclpy refuses every set).
    """

    def __init__(self, specs: Iterable[ParameterSpec]) -> None:
        self.specs: Dict[str, ParameterSpec] = {}
        for spec in specs:
            if spec.name in self.specs:
                raise ValueError(f'parameter {spec.name} is in the table twice')
            self.specs[spec.name] = spec

    def __getitem__(self, name: str) -> ParameterSpec:
        return self.specs[name]

    def declare(self, node: Node) -> Dict[str, Any]:
        """Declare every parameter on ``node``; the values it starts with, by name.

        A value from the command line that fails its spec raises NodeConfigError
        (``parameter <reason>``); string arrays come back as tuples.
        """
        return {name: declare_parameter(node, spec) for name, spec in self.specs.items()}

    def values(self, node: Node) -> Dict[str, Any]:
        """The node's value of every parameter now (after live sets), by name, as declared."""
        return {name: spec.coerce(node.get_parameter(name).value)
                for name, spec in self.specs.items()}

    def coerce(self, params: List[Parameter]) -> List[Parameter]:
        """The pre-set-parameters callback: an integer for a double parameter becomes a double.

        Register it once per node (``node.add_pre_set_parameters_callback``): rclpy joins the
        lists that several such callbacks return. Parameters not in the table pass unchanged.
        """
        from rclpy.parameter import Parameter
        converted = []
        for param in params:
            spec = self.specs.get(param.name)
            if (spec is not None and spec.type == ParameterType.PARAMETER_DOUBLE
                    and param.type_ == Parameter.Type.INTEGER):
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            converted.append(param)
        return converted

    def reason(self, params: Sequence[Parameter]) -> Optional[str]:
        """For a set-parameters callback: the first parameter's reason to refuse, or None."""
        for param in params:
            spec = self.specs.get(param.name)
            if spec is not None:
                why = spec.validate(param.value)
                if why is not None:
                    return why
        return None


def declare_parameter(node: Node, spec: ParameterSpec) -> Any:
    """Declare one parameter on ``node`` from its spec; its starting value (checked).

    rclpy refuses an override of another type than the declared one before any callback can
    convert it (an integer for a double), so the override is first read through a dynamically
    typed declaration, then checked and converted, then the parameter declared for good.
    """
    probe = node.declare_parameter(spec.name, _ros_value(spec.default),
                                   ParameterDescriptor(dynamic_typing=True)).value
    node.undeclare_parameter(spec.name)
    reason = spec.validate(probe)
    if reason is not None:
        raise NodeConfigError(f'parameter {reason}')
    value = spec.coerce(probe)
    node.declare_parameter(spec.name, _ros_value(value), spec.descriptor(), ignore_override=True)
    return value


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


_TYPE_NAMES = {ParameterType.PARAMETER_BOOL: 'bool', ParameterType.PARAMETER_INTEGER: 'integer',
               ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
               ParameterType.PARAMETER_STRING_ARRAY: 'string array'}


def reference_table(specs: Iterable[ParameterSpec]) -> str:
    """The parameters ``specs`` as a Markdown table (name, type, default, allowed values,
    when settable, description), one row each in their order, for a node's reference page."""
    rows = ['| parameter | type | default | allowed | settable | description |',
            '|---|---|---|---|---|---|']
    for spec in specs:
        bounds = spec.bounds
        allowed = (f'[{_number(bounds[0])}, {_number(bounds[1])}]' if bounds is not None
                   else ', '.join(f'`{c}`' for c in spec.choices) if spec.choices is not None
                   else '')
        cells = (f'`{spec.name}`', _TYPE_NAMES[spec.type], f'`{_default_text(spec.default)}`',
                 allowed, 'at start' if spec.read_only else 'live', spec.description)
        rows.append('| ' + ' | '.join(cell.replace('|', '\\|') for cell in cells) + ' |')
    return '\n'.join(rows) + '\n'


def _default_text(value: ParameterValue) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, tuple):
        return '[' + ', '.join(repr(v) for v in value) + ']'
    return _number(value)


SCENARIO_FILE = ParameterSpec(
    'scenario_file', '', 'YAML scenario file read by every node; empty: the default scenario',
    read_only=True)

AUTOSTART = ParameterSpec(
    'autostart', True, 'configure and activate at start (false: come up unconfigured, as a '
    'managed node, for ros2 lifecycle set NODE configure, then activate)', read_only=True)
