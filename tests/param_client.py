"""
What ``ros2 param list/get/set/dump`` do, as an rclpy client inside the test process.

The requests are the ros2cli ones (rcl_interfaces ListParameters, GetParameters in one batch,
SetParameters), and :meth:`ParamClient.dump` builds the YAML document of ``ros2 param dump``:
``{'/<node>': {'ros__parameters': {name: value, ...}}}`` (dotted names nested), values as
ros2cli writes them (an empty array as ``[]``).
"""

from typing import Any

import yaml


def parameter_value(value) -> Any:
    """Return the Python value of an rcl_interfaces/ParameterValue (None: not set)."""
    from rcl_interfaces.msg import ParameterType as T
    return {
        T.PARAMETER_NOT_SET: lambda: None,
        T.PARAMETER_BOOL: lambda: value.bool_value,
        T.PARAMETER_INTEGER: lambda: value.integer_value,
        T.PARAMETER_DOUBLE: lambda: value.double_value,
        T.PARAMETER_STRING: lambda: value.string_value,
        T.PARAMETER_BYTE_ARRAY: lambda: list(value.byte_array_value),
        T.PARAMETER_BOOL_ARRAY: lambda: list(value.bool_array_value),
        T.PARAMETER_INTEGER_ARRAY: lambda: list(value.integer_array_value),
        T.PARAMETER_DOUBLE_ARRAY: lambda: list(value.double_array_value),
        T.PARAMETER_STRING_ARRAY: lambda: list(value.string_array_value),
    }[value.type]()


class ParamClient:
    """
    Parameter services of one remote node.

    :param probe: a nodes_support.Probe (its node and context make the calls).
    :param node: the remote node's fully qualified name, e.g. ``/sim``.
    """

    def __init__(self, probe, node: str) -> None:
        self.probe = probe
        self.node = node

    def _call(self, service: str, cls, request, timeout: float = 10.0):
        return self.probe.call(f'{self.node}/{service}', cls, request, timeout)

    def names(self) -> list[str]:
        """``ros2 param list``."""
        from rcl_interfaces.srv import ListParameters
        return sorted(self._call('list_parameters', ListParameters,
                                 ListParameters.Request()).result.names)

    def get(self, names: list[str]) -> list:
        """Ask GetParameters in one batch; return the ParameterValues (empty: no answer)."""
        from rcl_interfaces.srv import GetParameters
        return list(self._call('get_parameters', GetParameters,
                               GetParameters.Request(names=names)).values)

    def describe(self, names: list[str]) -> list:
        """``ros2 param describe``: the ParameterDescriptors."""
        from rcl_interfaces.srv import DescribeParameters
        return list(self._call('describe_parameters', DescribeParameters,
                               DescribeParameters.Request(names=names)).descriptors)

    def values(self) -> dict[str, Any]:
        """Every parameter by name, asked in one batch as ``ros2 param dump`` does."""
        names = self.names()
        values = self.get(names)
        assert len(values) == len(names), \
            f'GetParameters of {len(names)} names answered {len(values)} values'
        return {n: parameter_value(v) for n, v in zip(names, values)}

    def dump(self) -> dict:
        """``ros2 param dump``: the YAML document (a dict) of every parameter."""
        params: dict[str, Any] = {}
        for name, value in self.values().items():
            box = params
            *path, leaf = name.split('.')
            for key in path:
                box = box.setdefault(key, {})
            box[leaf] = value
        return {self.node: {'ros__parameters': params}}

    def dump_text(self) -> str:
        """Return the dump as ros2cli writes it to a file."""
        return yaml.dump(self.dump(), default_flow_style=False)

    def set_value(self, name: str, value: Any):
        """``ros2 param set``: return the SetParametersResult."""
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        msg = Parameter(name, value=value).to_parameter_msg()
        response = self._call('set_parameters', SetParameters,
                              SetParameters.Request(parameters=[ParameterMsg(
                                  name=msg.name, value=msg.value)]))
        return response.results[0]
