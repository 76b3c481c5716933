# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
One rule for joint values against the robot's declared limits, with a units hint.

Every reader of joint values (the dataset CSV, ``sensor_msgs/JointState`` live and from bags,
the CAN map) applies it:

* a value within the limits, widened by :data:`LIMIT_MARGIN` of the range on each side (an
  end stop read with a little noise), is accepted, whatever its size: a wrist declared to
  +-400 degrees takes 6.98 rad;
* any other value is refused as outside the limits;
* the refusal says "looks like degrees" (or millimetres) only where the value lies *far*
  outside the limits, by more than their whole range, and its conversion to radians (metres)
  would lie inside them. A value just past a limit gets no hint: 0.49 rad on a +-0.4 rad
  joint is not degrees.
"""

import numpy as np

#: Share of a joint's range by which a reading may pass a limit and still be accepted.
LIMIT_MARGIN = 0.02
#: Per joint type: the factor from the unit a value may wrongly be in to SI, and the hint.
UNIT_SLIPS = {'revolute': (np.pi / 180.0, 'looks like degrees, expected radians'),
              'prismatic': (1e-3, 'looks like millimetres, expected metres')}


def accepted_bounds(limits, margin=LIMIT_MARGIN) -> tuple:
    """Return (lowest, highest) accepted values (n,) of joints with ``limits`` (n, 2)."""
    low, high = np.asarray(limits, dtype=float).T
    slack = margin * (high - low)
    return low - slack, high + slack


def outside_limits(values, limits, margin=LIMIT_MARGIN) -> np.ndarray:
    """Return a mask (like ``values`` (..., n)) of the values outside ``limits`` (n, 2)."""
    values = np.asarray(values, dtype=float)
    lowest, highest = accepted_bounds(limits, margin)
    return (values < lowest) | (values > highest)


def unit_hint(value, kind, low, high) -> str:
    """
    Return the units hint for ``value`` outside ``[low, high]``, or '' (module docstring).

    The hint needs both: the value lies outside by more than the range, and its conversion
    from degrees (revolute) or millimetres (prismatic) lies within the limits.
    """
    slip = UNIT_SLIPS.get(kind)
    if slip is None:
        return ''
    factor, hint = slip
    distance = max(low - value, value - high)
    converted = value * factor
    inside = not outside_limits([converted], [[low, high]])[0]
    return hint if distance > high - low and inside else ''


def limit_problem(name, value, kind, low, high) -> str:
    """Return the message for a value outside its limits, with the units hint if it has one."""
    hint = unit_hint(value, kind, low, high)
    return f'{name} = {value:g} is outside [{low:g}, {high:g}]' + (f': {hint}' if hint else '')


def first_limit_problem(values, names, kinds, limits):
    """
    Return ``(row, column, message)`` of the first value outside its limits, or None.

    ``values`` (N, n) in the order of ``names``, ``kinds`` and ``limits`` (n, 2).
    """
    values = np.asarray(values, dtype=float).reshape(-1, len(names))
    bad = np.argwhere(outside_limits(values, limits))
    if not bad.size:
        return None
    row, column = (int(i) for i in bad[0])
    low, high = (float(v) for v in np.asarray(limits, dtype=float)[column])
    return row, column, limit_problem(names[column], float(values[row, column]), kinds[column],
                                      low, high)
