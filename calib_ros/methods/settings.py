# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration methods' settings, in one table, and what they make of a method.

Each :class:`Setting` has a name (the calibrator's ROS parameter), a type and default, its
allowed values or range, its unit, its help, the methods it applies to, its command-line
option and the methods' constructor argument it sets: the three names of one setting, in one
place. The command line's options (:func:`calib_ros.cli.parser.build_parser`), the calibrator's
parameters with their descriptors and the parameter table of ``msg_docs/nodes.md`` are all
made from :data:`SETTINGS`, and :func:`method_settings` alone turns the chosen values into a
method's keyword arguments, so the same choices give the same model from either.

Values are in SI units (m); the command line takes lengths in mm, as the reports print them
(``cli_per_unit``). The run's seed is not a method setting: it is the recalibration's.
"""

from dataclasses import dataclass
import math
import os

from calib_ros.errors import ConfigError
from calib_ros.methods.adjoint import FEATURES, INPUT_CHOICES
from calib_ros.methods.elga_relm import RELM_INPUTS
from calib_ros.methods.factories import LM_METHODS
from calib_ros.methods.lm import LOSSES, SOLVERS
from calib_ros.methods.registry import METHODS
from calib_ros.methods.relm import ACTIVATIONS

ELGA_METHODS = ('elga', 'elga-relm')
ADJOINT_METHODS = tuple(sorted(name for name in METHODS if name.startswith('adjoint-')))
#: The methods that can place the base and the target (the others work in the base frame).
PLACING_METHODS = (*ADJOINT_METHODS, *LM_METHODS, 'rigid', 'auto')


@dataclass(frozen=True)
class Setting:
    """
    One setting of the calibration methods.

    ``refused_elsewhere``: why a method outside ``methods`` cannot take it, where a value other
    than the default is then an error rather than ignored, since the method would silently
    answer another question (the points in the tracker's frame for a method that works in
    the base frame).
    ``cli_per_unit``: the command line's units in one of the setting's (1000: mm for m).
    ``cli_default``: where the command line's default differs for a reason of its own, a
    function that returns it.
    ``argument``: the keyword argument of the methods' constructors that it sets; empty where
    :func:`method_settings` derives the methods' arguments from it.
    """

    name: str
    default: object
    meaning: str
    methods: tuple
    cli: str
    argument: str
    choices: tuple = ()
    low: float = None
    high: float = None
    units: str = ''
    cli_units: str = ''
    cli_per_unit: float = 1.0
    refused_elsewhere: str = ''
    cli_default: object = None

    @property
    def value_type(self) -> type:
        """Return the type of the setting's values."""
        return type(self.default)

    def to_cli(self, value):
        """Return ``value`` (SI) in the command line's units (unchanged where they are SI)."""
        return value * self.cli_per_unit if self.cli_per_unit != 1.0 else value

    def from_cli(self, value):
        """Return the command line's ``value`` in SI units (unchanged where they are SI)."""
        return value / self.cli_per_unit if self.cli_per_unit != 1.0 else value

    @property
    def applies_to(self) -> str:
        """Return the methods it applies to, as the help says them."""
        return ', '.join(_short(self.methods))

    @property
    def description(self) -> str:
        """Return the help with the methods it applies to and its unit."""
        units = f' Unit: {self.units}.' if self.units else ''
        return f'{self.applies_to}: {self.meaning}{units}'

    def refusal(self, value):
        """Return why ``value`` cannot be this setting's, or None."""
        if self.value_type is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, self.value_type) or \
                (self.value_type is float and not math.isfinite(value)):
            return f'{self.name}: expected a finite {self.value_type.__name__}, got {value!r}'
        if self.choices and value not in self.choices:
            return f'{self.name}: {value!r} is not one of {list(self.choices)}'
        if (self.low is not None and value < self.low) or \
                (self.high is not None and value > self.high):
            return f'{self.name}: {value!r} is outside [{self.low}, {self.high}]'
        return None


def _short(methods) -> list:
    """Name the method families as the documents do (adjoint-*, lm*, elga*)."""
    families = {'adjoint-*': ADJOINT_METHODS, 'lm*': LM_METHODS}
    names, rest = [], list(methods)
    for label, family in families.items():
        if set(family) <= set(rest) and len(family) > 1:
            names.append(label)
            rest = [name for name in rest if name not in family]
    return names + rest


#: Every method setting; the calibrator's parameters and the command line are made from it.
SETTINGS = (
    Setting('elga_pop_size', 30, 'the ELGA population.', ELGA_METHODS, '--pop-size',
            'pop_size', low=2, high=100000),
    Setting('elga_generations', 50, 'the ELGA generations.', ELGA_METHODS, '--generations',
            'maxiter', low=1, high=100000),
    Setting('elga_error_limit', 0.1, 'the ELGA error limit (fitness = limit - RMSE).',
            ELGA_METHODS, '--error-limit', 'error_limit', low=1e-6, high=100.0, units='m',
            cli_units='mm', cli_per_unit=1000.0),
    Setting('elga_resolution', 0.001, 'the ELGA coding resolution of the parameters.',
            ELGA_METHODS, '--resolution', 'resolution', low=1e-9, high=1.0, units='m',
            cli_units='mm', cli_per_unit=1000.0),
    Setting('relm_hidden_nodes', 140, 'the RELM hidden nodes.', ('elga-relm',), '--hidden-nodes',
            'n_hidden', low=1, high=100000),
    Setting('relm_lambda', 1.0, 'the RELM regularization (0: plain ELM).', ('elga-relm',),
            '--lambda', 'alpha', low=0.0),
    Setting('relm_activation', 'sigmoid', 'the RELM activation.', ('elga-relm',), '--activation',
            'activation', choices=tuple(ACTIVATIONS)),
    Setting('relm_inputs', 'cv', 'the RELM inputs (cv: the position, as the paper, or with the '
            'readings, by pose-disjoint CV).', ('elga-relm',), '--relm-inputs', 'relm_inputs',
            choices=tuple(RELM_INPUTS)),
    Setting('lm_solver', 'lm', "scipy's least_squares method (trf with "
            'bounds).', LM_METHODS, '--solver', 'solver', choices=tuple(SOLVERS)),
    Setting('lm_loss', 'linear', 'the robust loss (other than linear: the trf '
            'solver).', LM_METHODS, '--loss', 'loss', choices=tuple(LOSSES)),
    Setting('lm_compliance', True, "identify a serial arm's joint compliance under "
            'gravity too (false: leave it out).', ('lm', 'lm-relm'),
            '--no-compliance', 'compliance', refused_elsewhere='has no joint compliance stage'),
    Setting('estimate_base', False, "the tracker points are in the tracker's frame; fit the "
            'base-from-tracker transform too.', PLACING_METHODS, '--estimate-base',
            'estimate_base', refused_elsewhere='works in the base frame'),
    Setting('estimate_tool', False, "fit the target's offset on the flange too (the roof "
            "bolter's lm* always do).", PLACING_METHODS, '--estimate-tool', 'estimate_tool',
            refused_elsewhere='works in the base frame'),
    Setting('adjoint_degree', 2, 'the polynomial degree of the error-parameter regressions.',
            ADJOINT_METHODS, '--degree', 'degree', low=1, high=5),
    Setting('adjoint_inputs', 'position+joints', 'the inputs of the regressions (cv: chosen by '
            'pose-disjoint CV).', ADJOINT_METHODS, '--regression-inputs', 'inputs',
            choices=tuple(INPUT_CHOICES)),
    Setting('adjoint_features', 'powers', "the regressions' features: the paper's powers, or "
            'all monomials.', ADJOINT_METHODS, '--features', 'features', choices=tuple(FEATURES)),
    Setting('paper_stages', False, "the paper's stages as they are: adjoint-* without the "
            'constant-error stage; elga* without the CV gate that keeps ELGA and the RELM '
            "only where they beat the stage below (relm_inputs cv becomes the paper's "
            'position).', (*ELGA_METHODS, *ADJOINT_METHODS), '--paper-stages', ''),
    Setting('auto_jobs', 1, "processes that fit auto's folds, a fold's candidates in one (on "
            'the machine, more than 1 takes cores from the sensor path while it runs).',
            ('auto',), '--jobs', 'n_jobs', low=1, high=64,
            cli_default=lambda: os.cpu_count() or 1),
)
BY_NAME = {setting.name: setting for setting in SETTINGS}


def method_settings(method, values=None) -> dict:
    """
    Return ``method``'s keyword arguments for the chosen ``values`` ({name: value}).

    Names not given take their default. Unknown names, values a setting cannot take, and a
    ``refused_elsewhere`` setting changed for a method it does not apply to raise
    :class:`ConfigError`.
    """
    if method not in METHODS:
        raise ConfigError(f'method: expected one of {sorted(METHODS)}, got {method!r}')
    values = dict(values or {})
    unknown = sorted(set(values) - set(BY_NAME))
    if unknown:
        raise ConfigError(f'unknown method settings {unknown}; known: {sorted(BY_NAME)}')
    for name, value in values.items():
        refusal = BY_NAME[name].refusal(value)
        if refusal:
            raise ConfigError(refusal)
    chosen = {setting.name: values.get(setting.name, setting.default) for setting in SETTINGS}
    for setting in SETTINGS:
        if setting.refused_elsewhere and method not in setting.methods and \
                chosen[setting.name] != setting.default:
            raise ConfigError(f'{setting.name} ({setting.cli}) is for {setting.applies_to}; '
                              f'{method} {setting.refused_elsewhere}')
    arguments = {setting.argument: chosen[setting.name] for setting in SETTINGS
                 if setting.argument and method in setting.methods}
    if arguments.get('compliance') is True:
        # Only a choice to leave it out: the roof bolter's least squares has no such stage.
        del arguments['compliance']
    paper = chosen['paper_stages']
    if method in ADJOINT_METHODS:
        arguments['identify_constant'] = not paper
    elif method in ELGA_METHODS:
        arguments['stage_gate'] = not paper
        if paper and arguments.get('relm_inputs') == 'cv':
            # The paper's stages have no CV to choose the inputs by: its own, the position.
            arguments['relm_inputs'] = 'position'
    return arguments
    settings = {'pop_size': chosen['elga_pop_size'], 'maxiter': chosen['elga_generations'],
                'error_limit': chosen['elga_error_limit'],
                'resolution': chosen['elga_resolution'], 'stage_gate': not paper}
    if method == 'elga-relm':
        # The paper's stages have no CV to choose the inputs by: its own, the position.
        inputs = chosen['relm_inputs']
        settings.update(n_hidden=chosen['relm_hidden_nodes'], alpha=chosen['relm_lambda'],
                        activation=chosen['relm_activation'],
                        relm_inputs='position' if paper and inputs == 'cv' else inputs)
    return settings
