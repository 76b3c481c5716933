# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What a calibration method is, declared once beside its estimator: :class:`MethodSpec`.

A method's module declares, with its estimator class, the spec of each method name it
serves: how the estimator is made for a robot (and that it refuses a robot it does not
apply to), how a model file's state is read back, the rows of the settings table it takes
(:class:`Setting`), how a model file of an older version is brought up to date, and its
place in ``auto``'s race; its lines in the report are its estimator's ``summary_lines``.
:mod:`calib_ros.methods.catalog` collects them; the command line's options, the
calibrator's parameters, auto's candidates, the model file and the report all read them
from there, so a method is added by one module.
"""

from dataclasses import dataclass, field
import math
from typing import Callable


@dataclass(frozen=True)
class Setting:
    """
    One setting of the calibration methods: a row of the settings table.

    ``name`` is the calibrator's ROS parameter, ``cli`` the command line's option and
    ``argument`` the keyword argument of the methods' constructors that it sets (empty where
    the specs' ``arguments`` derive the methods' arguments from it): the three names of one
    setting, in one place. ``methods``: the methods that take it, filled in by the catalog
    from the specs that list the row.
    ``refused_elsewhere``: why a method outside ``methods`` cannot take it, where a value other
    than the default is then an error rather than ignored, since the method would silently
    answer another question (the points in the tracker's frame for a method that works in
    the base frame).
    ``cli_per_unit``: the command line's units in one of the setting's (1000: mm for m).
    ``cli_default``: where the command line's default differs for a reason of its own, a
    function that returns it.
    """

    name: str
    default: object
    meaning: str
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
    methods: tuple = ()
    #: How the methods' help names them (``_short``): set by the catalog with ``methods``.
    applies_to: str = ''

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


#: The settings of the methods that can place the base and the target in the tracker's frame.
ESTIMATE_BASE = Setting(
    'estimate_base', False, "the tracker points are in the tracker's frame; fit the "
    'base-from-tracker transform too.', '--estimate-base', 'estimate_base',
    refused_elsewhere='works in the base frame')
ESTIMATE_TOOL = Setting(
    'estimate_tool', False, "fit the target's offset on the flange too (the roof "
    "bolter's lm* always do).", '--estimate-tool', 'estimate_tool',
    refused_elsewhere='works in the base frame')
PLACING_SETTINGS = (ESTIMATE_BASE, ESTIMATE_TOOL)
#: The papers' stages as they are, for the methods of the papers.
PAPER_STAGES = Setting(
    'paper_stages', False, "the paper's stages as they are: adjoint-* without the "
    'constant-error stage; elga* without the CV gate that keeps ELGA and the RELM '
    "only where they beat the stage below (relm_inputs cv becomes the paper's "
    'position).', '--paper-stages', '')


def _no_more_arguments(chosen, arguments) -> dict:
    return arguments


@dataclass(frozen=True)
class RaceEntry:
    """
    One of ``auto``'s candidates: its method so configured, and its place in the race.

    ``order``: the candidates race in increasing order (ties go to the earlier one): the
    rigid fit first of all, then the fast ones. ``settings``: the constructor's arguments
    that differ from the method's defaults, as the candidate's label shows them
    (``lm-relm:cv_folds=3``).
    """

    order: float
    settings: tuple = ()

    def label(self, method) -> str:
        """Return the candidate's label: the method, and its settings after a colon."""
        if not self.settings:
            return method
        return method + ':' + ','.join(
            f'{key}=' + ('/'.join(str(v) for v in value) if isinstance(value, tuple)
                         else str(value)) for key, value in self.settings)


@dataclass(frozen=True)
class MethodSpec:
    """
    A calibration method by name, declared beside its estimator.

    ``make(robot, **arguments)``: the unfitted estimator for ``robot`` (a RoofBolterKinematics,
    a SerialArm, or None for the roof bolter), raising ConfigError where the method does not
    apply to it. ``read(state, method, kinematics)``: the fitted estimator of a model file's
    state. ``settings``: the rows of the settings table it takes. ``arguments(chosen,
    arguments)``: the constructor's arguments made of the chosen settings ({name: value})
    and of the rows' arguments, where a setting is not one argument.
    ``migrations``: {version: step(state)} that brings the method's state of a model file of
    that version to the next, in place, beside the file's own step. ``race``: ``auto``'s
    candidates of this method (:class:`RaceEntry`). ``family``: how the settings' help names
    a group of methods (``lm*``). ``places_frames``: it fits the tracker's frame and the
    target where asked (``estimate_base``, ``estimate_tool``). ``tool_with_base``: placing
    the base, it fits the target's offset too. ``shares_stages``: it takes a ``memory`` (a
    StageMemory) that fits of the same samples share. ``geometric``: a geometric model alone,
    what a learned candidate must not be clearly worse than beyond the trained ranges.
    ``read`` is None for a method whose files are its choice's (``auto``).
    """

    name: str
    make: Callable
    read: Callable
    settings: tuple = ()
    arguments: Callable = _no_more_arguments
    migrations: dict = field(default_factory=dict)
    race: tuple = ()
    family: str = ''
    places_frames: bool = False
    tool_with_base: bool = False
    shares_stages: bool = False
    geometric: bool = False
