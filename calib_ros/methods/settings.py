# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration methods' settings, in one table, and what they make of a method.

The rows (:class:`~calib_ros.methods.spec.Setting`) are declared by the methods' specs;
:func:`settings_table` collects them, each with the methods that list it. The command line's
options (:func:`calib_ros.cli.parser.build_parser`), the calibrator's parameters with their
descriptors and the parameter table of ``msg_docs/nodes.md`` are all made from it, and
:func:`method_settings` alone turns the chosen values into a method's keyword arguments, so
the same choices give the same model from either.

Values are in SI units (m); the command line takes lengths in mm, as the reports print them
(``cli_per_unit``). The run's seed is not a method setting: it is the recalibration's.
"""

from dataclasses import replace

from calib_ros.errors import ConfigError
from calib_ros.methods.registry import method_specs, spec_of


def _short(methods, families) -> list:
    """Name the method families as the documents do (``adjoint-*``, ``lm*``)."""
    names, rest = [], list(methods)
    for label, family in sorted(families.items()):
        if set(family) <= set(rest) and len(family) > 1:
            names.append(label)
            rest = [name for name in rest if name not in family]
    return names + rest


def settings_table() -> tuple:
    """Return every method setting, in the order the specs list them, with their methods."""
    specs = method_specs()
    rows, families = {}, {}
    for name, spec in specs.items():
        for row in spec.settings:
            rows.setdefault(row.name, (row, []))[1].append(name)
        if spec.family:
            families.setdefault(spec.family, []).append(name)
    return tuple(replace(row, methods=tuple(methods),
                         applies_to=', '.join(_short(methods, families)))
                 for row, methods in rows.values())


def setting_named(name: str):
    """Return the row of the setting ``name``; ConfigError if there is none."""
    for setting in settings_table():
        if setting.name == name:
            return setting
    raise ConfigError(f'unknown method setting {name!r}')


def method_settings(method, values=None) -> dict:
    """
    Return ``method``'s keyword arguments for the chosen ``values`` ({name: value}).

    Names not given take their default. Unknown names, values a setting cannot take, and a
    ``refused_elsewhere`` setting changed for a method it does not apply to raise
    :class:`ConfigError`.
    """
    spec = spec_of(method)
    table = {setting.name: setting for setting in settings_table()}
    values = dict(values or {})
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ConfigError(f'unknown method settings {unknown}; known: {sorted(table)}')
    for name, value in values.items():
        refusal = table[name].refusal(value)
        if refusal:
            raise ConfigError(refusal)
    chosen = {name: values.get(name, setting.default) for name, setting in table.items()}
    for setting in table.values():
        if setting.refused_elsewhere and method not in setting.methods and \
                chosen[setting.name] != setting.default:
            raise ConfigError(f'{setting.name} ({setting.cli}) is for {setting.applies_to}; '
                              f'{method} {setting.refused_elsewhere}')
    arguments = {setting.argument: chosen[setting.name] for setting in spec.settings
                 if setting.argument}
    return spec.arguments(chosen, arguments)
