# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The methods' settings table: what each setting does to which method, and the CLI made of it."""

from calib_ros.cli.common import method_settings_of
from calib_ros.cli.parser import build_parser
from calib_ros.errors import ConfigError
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method, method_names
from calib_ros.methods.settings import method_settings, setting_named, settings_table
import pytest

#: A robot each method applies to: the roof bolter for Method A, a serial arm for the rest.
ROBOTS = {name: 'roof_bolter' if name.startswith('elga') else 'kuka_lbr_iiwa_7_r800'
          for name in method_names()}


def other_value(setting):
    """Return a value of ``setting`` other than its default, within its range."""
    if setting.value_type is bool:
        return not setting.default
    if setting.choices:
        return next(choice for choice in setting.choices if choice != setting.default)
    value = setting.default + 1 if setting.value_type is int else setting.default * 2
    return value if setting.high is None or value <= setting.high else setting.default - 1


def cli_arguments(method, values) -> list:
    """Return the command line that chooses ``values`` (SI) for ``method``."""
    arguments = ['calibrate', '--data', 'train.csv', '--out', 'model.json', '--method', method]
    for name, value in values.items():
        setting = setting_named(name)
        if setting.value_type is bool:
            arguments += [setting.cli] if value != setting.default else []
        else:
            arguments += [setting.cli, str(setting.to_cli(value))]
    return arguments


def applicable(method):
    return [setting for setting in settings_table() if method in setting.methods]


@pytest.mark.parametrize('method', method_names())
def test_every_method_is_built_with_its_default_and_its_other_settings(method):
    robot = load_robot(ROBOTS[method])
    make_method(method, robot, **method_settings(method))
    chosen = {setting.name: other_value(setting) for setting in applicable(method)}
    # The roof bolter's least squares has no compliance and no reading-error stage to leave
    # out: each refused clearly.
    for name, stage in (('lm_compliance', 'joint compliance'),
                        ('lm_reading_errors', 'reading-error')):
        if ROBOTS[method] == 'roof_bolter' and name in chosen:
            with pytest.raises(ConfigError, match=f'no {stage} stage'):
                make_method(method, robot, **method_settings(method, {name: chosen[name]}))
            del chosen[name]
    make_method(method, robot, **method_settings(method, chosen))


@pytest.mark.parametrize('method', method_names())
def test_a_setting_changes_the_methods_it_applies_to_and_no_other(method):
    defaults = method_settings(method)
    for setting in settings_table():
        value = other_value(setting)
        if method in setting.methods:
            assert method_settings(method, {setting.name: value}) != defaults, setting.name
        elif setting.refused_elsewhere:
            with pytest.raises(ConfigError, match=f'{setting.name} .* is for '):
                method_settings(method, {setting.name: value})
        else:
            assert method_settings(method, {setting.name: value}) == defaults, setting.name


@pytest.mark.parametrize('method', method_names())
def test_each_setting_reaches_its_methods_as_the_argument_the_table_names(method):
    """The table's third name of a setting is the methods' keyword that takes its value."""
    for setting in applicable(method):
        value = other_value(setting)
        arguments = method_settings(method, {setting.name: value})
        if setting.argument:
            assert arguments[setting.argument] == value, setting.name
        else:   # paper_stages: what it turns off
            assert not arguments[{'elga': 'stage_gate', 'elga-relm': 'stage_gate'}.get(
                method, 'identify_constant')], setting.name


@pytest.mark.parametrize('method', method_names())
def test_the_command_lines_defaults_are_the_tables(method):
    args = build_parser().parse_args(cli_arguments(method, {}))
    settings = method_settings_of(args)
    assert settings.pop('seed', None) is None
    jobs = {'n_jobs': args.auto_jobs} if method == 'auto' else {}   # one per core, by design
    assert settings == {**method_settings(method), **jobs}
    chosen = {setting.name: other_value(setting) for setting in applicable(method)}
    args = build_parser().parse_args(cli_arguments(method, chosen))
    assert {k: v for k, v in method_settings_of(args).items() if k != 'seed'} == \
        method_settings(method, chosen)


@pytest.mark.parametrize('values, match', [
    ({'elga_pop_size': 1}, 'outside'), ({'relm_activation': 'relu'}, 'not one of'),
    ({'relm_lambda': float('nan')}, 'finite'), ({'adjoint_degree': '2'}, 'expected a finite int'),
    ({'pop_size': 30}, 'unknown method settings'),
])
def test_values_a_setting_cannot_take_are_refused_by_name(values, match):
    with pytest.raises(ConfigError, match=match):
        method_settings('elga-relm', values)
    with pytest.raises(ConfigError, match='expected one of'):
        method_settings('newton', {})


@pytest.mark.parametrize('method', method_names())
def test_the_tables_defaults_are_the_methods_own(method):
    """With no setting given, make_method builds what the command line and the node build."""
    robot = load_robot(ROBOTS[method])
    bare = make_method(method, robot).get_params(deep=False)
    assert make_method(method, robot, **method_settings(method)).get_params(deep=False) == bare
