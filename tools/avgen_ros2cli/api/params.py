"""Parameters of remote nodes over the standard rcl_interfaces services, as ros2param uses them."""

from __future__ import annotations

from typing import Any

import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters

from avgen_ros2cli.api.graph import CliNode, NodeName, absolute_name

SERVICE_TIMEOUT = 5.0  # ros2param's wait_for_service timeout

_FIELDS = {
    ParameterType.PARAMETER_BOOL: "bool_value",
    ParameterType.PARAMETER_INTEGER: "integer_value",
    ParameterType.PARAMETER_DOUBLE: "double_value",
    ParameterType.PARAMETER_STRING: "string_value",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte_array_value",
    ParameterType.PARAMETER_BOOL_ARRAY: "bool_array_value",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
    ParameterType.PARAMETER_STRING_ARRAY: "string_array_value",
}

TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "boolean",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte array",
    ParameterType.PARAMETER_BOOL_ARRAY: "boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
    ParameterType.PARAMETER_NOT_SET: "not set",
}

# `ros2 param get`'s label for each type.
LABELS = {
    ParameterType.PARAMETER_BOOL: "Boolean value is:",
    ParameterType.PARAMETER_INTEGER: "Integer value is:",
    ParameterType.PARAMETER_DOUBLE: "Double value is:",
    ParameterType.PARAMETER_STRING: "String value is:",
    ParameterType.PARAMETER_BYTE_ARRAY: "Byte values are:",
    ParameterType.PARAMETER_BOOL_ARRAY: "Boolean values are:",
    ParameterType.PARAMETER_INTEGER_ARRAY: "Integer values are:",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "Double values are:",
    ParameterType.PARAMETER_STRING_ARRAY: "String values are:",
}


def value_from_string(text: str) -> ParameterValue:
    """A ParameterValue typed from the YAML reading of ``text``, as ``ros2 param set`` types it.

    bool / int / float / homogeneous lists of them or of strings keep their type; anything else
    (a mapping, a mixed list, text that is not YAML) is set as the string itself.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        data = text
    value = ParameterValue()
    if isinstance(data, bool):
        value.type, value.bool_value = ParameterType.PARAMETER_BOOL, data
    elif isinstance(data, int):
        value.type, value.integer_value = ParameterType.PARAMETER_INTEGER, data
    elif isinstance(data, float):
        value.type, value.double_value = ParameterType.PARAMETER_DOUBLE, data
    elif isinstance(data, list) and all(isinstance(v, bool) for v in data):
        value.type, value.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, data
    elif isinstance(data, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in data):
        value.type, value.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, data
    elif isinstance(data, list) and all(isinstance(v, float) for v in data):
        value.type, value.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, data
    elif isinstance(data, list) and all(isinstance(v, str) for v in data):
        value.type, value.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, data
    else:
        value.type = ParameterType.PARAMETER_STRING
        value.string_value = data if isinstance(data, str) else text
    return value


def raw_value(value: ParameterValue) -> Any:
    """The field of ``value`` that its type selects (arrays as the message holds them)."""
    field = _FIELDS.get(value.type)
    return None if field is None else getattr(value, field)


def python_value(value: ParameterValue) -> Any:
    """The value as plain Python (arrays as lists), for YAML dumps."""
    data = raw_value(value)
    return data if data is None or isinstance(data, (bool, int, float, str)) else list(data)


def find_node(cli: CliNode, node_name: str, include_hidden: bool, timeout: float) -> NodeName:
    """The discovered node called ``node_name``; RuntimeError('Node not found') as ros2param."""
    matches = cli.wait_for_node(absolute_name(node_name), timeout, include_hidden=include_hidden)
    if not matches:
        raise RuntimeError("Node not found")
    return matches[0]


def list_parameters(cli: CliNode, node: str, prefixes: list[str] | None = None) -> list[str]:
    request = ListParameters.Request()
    request.prefixes = list(prefixes or [])
    return list(cli.call(ListParameters, f"{node}/list_parameters", request, SERVICE_TIMEOUT).result.names)


def get_parameters(cli: CliNode, node: str, names: list[str]) -> list[ParameterValue]:
    request = GetParameters.Request(names=names)
    return list(cli.call(GetParameters, f"{node}/get_parameters", request, SERVICE_TIMEOUT).values)


def set_parameter(cli: CliNode, node: str, name: str, value: ParameterValue) -> Any:
    request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    results = cli.call(SetParameters, f"{node}/set_parameters", request, SERVICE_TIMEOUT).results
    return results[0]


def describe_parameters(cli: CliNode, node: str, names: list[str]) -> list[Any]:
    request = DescribeParameters.Request(names=names)
    return list(cli.call(DescribeParameters, f"{node}/describe_parameters", request, SERVICE_TIMEOUT).descriptors)


def describe_lines(descriptor: Any) -> list[str]:
    """``ros2 param describe``'s lines for one ParameterDescriptor, as ros2param prints them: the
    description only when there is one, ``Constraints:`` always, then read-only, the first range
    (its step only when nonzero) and the additional constraints, each only when set."""
    lines = [f"Parameter name: {descriptor.name}", f"  Type: {TYPE_NAMES.get(descriptor.type, 'unknown')}"]
    if descriptor.description:
        lines.append(f"  Description: {descriptor.description}")
    lines.append("  Constraints:")
    if descriptor.read_only:
        lines.append("    Read only: true")
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if ranges:
        lines += [f"    Min value: {ranges[0].from_value}", f"    Max value: {ranges[0].to_value}"]
        if ranges[0].step:
            lines.append(f"    Step: {ranges[0].step}")
    if descriptor.additional_constraints:
        lines.append(f"    Additional constraints: {descriptor.additional_constraints}")
    return lines
