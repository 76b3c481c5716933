# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The methods that fit one model, collected from their modules' specs, and the way to add one.

Each method's module declares the :class:`~calib_ros.methods.spec.MethodSpec` of its methods
(``SPECS``); :func:`register` adds another (a method of a package of one's own). ``auto``
races these; :mod:`calib_ros.methods.registry` adds ``auto`` itself.
"""

from calib_ros.errors import ConfigError
from calib_ros.methods import adjoint, elga_relm, least_squares, rigid
from calib_ros.methods.spec import MethodSpec

_SPECS = {}


def register(spec: MethodSpec) -> MethodSpec:
    """
    Add a method: from then on the command line, the calibrator and auto's race offer it.

    ConfigError where its name is taken, or where one of its settings has the name of
    another's row (a setting of several methods is one row, listed by each).
    """
    if not isinstance(spec, MethodSpec):
        raise ConfigError(f'register: expected a MethodSpec, got {type(spec).__name__}')
    if spec.name in _SPECS or spec.name == 'auto':
        raise ConfigError(f'register: a method {spec.name!r} exists already')
    rows = {row.name: row for other in _SPECS.values() for row in other.settings}
    for row in spec.settings:
        if row.name in rows and rows[row.name] is not row:
            raise ConfigError(f'register: {spec.name}: setting {row.name!r} is already a row '
                              'of other methods; list that row instead')
    _SPECS[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Take the method ``name`` away again (a test's own method, once the test is done)."""
    _SPECS.pop(name, None)


def single_methods() -> dict:
    """Return {name: MethodSpec} of every method that fits one model, in registration order."""
    return dict(_SPECS)


for _module in (rigid, elga_relm, least_squares, adjoint):
    for _spec in _module.SPECS:
        register(_spec)
