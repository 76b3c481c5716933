# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Declaring ROS parameters with descriptors, and checking new values in one place."""

from calib_ros.kinematics.robot import BUILT_IN, robot_of_parameters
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
        """Declare ``name`` with a descriptor (unless it is declared); return its value."""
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
        # A managed node declares at each configure: the second time, the value set stays.
        if not self._node.has_parameter(name):
            self._node.declare_parameter(name, default, descriptor)
        value = self._node.get_parameter(name).value
        refusal = self._refusal(name, value)
        if refusal:
            raise ValueError(refusal)
        return value

    def declare_robot(self):
        """
        Declare ``robot``, ``robot_description``, ``base_link`` and ``tip_link``; return the robot.

        Read-only: the robot decides the joints every message is checked against.
        """
        robot = self.declare('robot', 'roof_bolter', 'The robot: a built-in name '
                             f'({", ".join(BUILT_IN)}), a YAML description (config/'
                             'roof_bolter.yaml is the built-in roof bolter) or a URDF file. '
                             'Joint names, types and limits come from it.', read_only=True)
        description = self.declare('robot_description', '', 'The URDF XML of the robot, as '
                                   'robot_state_publisher takes it; when not empty it is used '
                                   'instead of robot.', read_only=True)
        base_link = self.declare('base_link', '', 'URDF: the first link of the chain (empty: '
                                 'the root link).', read_only=True)
        tip_link = self.declare('tip_link', '', 'URDF: the link whose origin is measured '
                                '(empty: the only leaf).', read_only=True)
        return robot_of_parameters(robot, description, base_link, tip_link)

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
