# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Declaring ROS parameters with descriptors, and checking new values in one place."""

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)


class ParameterDeclarations:
    """
    The parameters of one node: descriptors, allowed values and checks of new values.

    rclpy enforces the ranges and read-only flags of the descriptors; :meth:`validate`, the
    node's on-set callback, adds the allowed values and any further ``check`` (a callable that
    returns a reason to refuse, or None).
    """

    def __init__(self, node):
        self._node = node
        self._choices = {}
        self._checks = {}

    def declare(self, name, default, description, *, low=None, high=None, read_only=False,
                choices=None, check=None):
        """Declare ``name`` with a descriptor; return its value."""
        extra = f' One of: {", ".join(choices)}.' if choices else ''
        descriptor = ParameterDescriptor(description=description + extra, read_only=read_only)
        if low is not None or high is not None:
            if isinstance(default, bool) or not isinstance(default, (int, float)):
                raise TypeError(f'{name}: a range needs a numeric default')
            if isinstance(default, int):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(low if low is not None else -2 ** 31),
                    to_value=int(high if high is not None else 2 ** 31 - 1), step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low if low is not None else -1e300),
                    to_value=float(high if high is not None else 1e300), step=0.0)]
        if choices:
            self._choices[name] = tuple(choices)
        if check:
            self._checks[name] = check
        self._node.declare_parameter(name, default, descriptor)
        value = self._node.get_parameter(name).value
        refusal = self._refusal(name, value)
        if refusal:
            raise ValueError(refusal)
        return value

    def _refusal(self, name, value):
        allowed = self._choices.get(name)
        if allowed is not None and value not in allowed:
            return f'{name}: {value!r} is not one of {list(allowed)}'
        check = self._checks.get(name)
        return check(value) if check else None

    def validate(self, parameters) -> SetParametersResult:
        """Refuse new values outside the allowed ones, naming the reason; the old value stays."""
        for parameter in parameters:
            refusal = self._refusal(parameter.name, parameter.value)
            if refusal:
                return SetParametersResult(successful=False, reason=refusal)
        return SetParametersResult(successful=True)
