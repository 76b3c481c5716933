# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's ROS parameters: their declarations, and the configurations read from them.

Every parameter is declared here with its descriptor; the method settings come from their
one table (:func:`calib_ros.methods.settings.settings_table`), which the command line's
options are made from too. The readers take ``get(name)``, the parameter's current value, so that a
configuration is read afresh each time: parameters may change at run time.
"""

import os
from pathlib import Path

from calib_ros.methods.registry import method_names
from calib_ros.methods.selection import POSE_TOLERANCE
from calib_ros.methods.settings import method_settings, settings_table
from calib_ros.workflow.guidance import CRITERIA, GuidanceConfig
from calib_ros.workflow.health import HealthConfig
from calib_ros.workflow.pairing import PairingConfig
import numpy as np

#: The values of the ``heal`` parameter.
HEAL_POLICIES = ('off', 'auto')
PAIRING_PARAMETERS = ('dwell_s', 'joint_tolerance', 'point_tolerance', 'min_points',
                      'max_point_lag_s')
HEALTH_PARAMETERS = {'health_window': 'window', 'health_min_checks': 'min_checks',
                     'health_warn_alpha': 'warn_alpha', 'health_error_alpha': 'error_alpha'}
#: Without a model's held-out errors, the error per axis the guidance assumes (m).
PLAN_NOISE_DEFAULT_M = 1e-3


def default_data_dir(robot_name='roof_bolter') -> str:
    """
    Return ``$ROS_HOME/calib_ros`` (``~/.ros`` when ROS_HOME is unset) for the roof bolter.

    Another robot's samples go to ``$ROS_HOME/calib_ros/<robot name>``: a store holds one
    robot's joints.
    """
    root = Path(os.environ.get('ROS_HOME', Path.home() / '.ros')) / 'calib_ros'
    return str(root if robot_name == 'roof_bolter' else root / robot_name)


def declare_calibrator_parameters(params, robot_name, method_refusal) -> tuple:
    """
    Declare the calibrator's parameters on ``params`` (a ParameterDeclarations).

    ``method_refusal(method)`` says why a method cannot calibrate the node's robot, or None.
    Return the read-only paths and frame: (frame_id, data_dir, model_path).
    """
    declare = params.declare
    frame_id = declare('frame_id', 'base_link', 'Frame of the tracker points and of the '
                       "published poses (the machine base, or the tracker's frame with "
                       'estimate_base).', read_only=True)
    declare('dwell_s', 1.0, 'Seconds the joints must be static to form a sample.',
            low=0.01, high=3600.0)
    declare('joint_tolerance', 2e-4, 'Largest joint change (rad or m) still static.',
            low=1e-9, high=1.0)
    declare('point_tolerance', 5e-4, 'Largest tracker point spread (m) of a sample.',
            low=1e-9, high=1.0)
    declare('min_points', 5, 'Fewest tracker points in the dwell window of a sample.',
            low=1, high=100000)
    declare('max_point_lag_s', 0.5, 'How late (in stamps) tracker points may arrive '
            'after the joint states of their dwell.', low=0.001, high=3600.0)
    declare('max_stamp_future_s', 60.0, 'Drop messages stamped further ahead of this '
            "node's clock (s); 0 disables (a twin faster than real time).", low=0.0,
            high=1e9)
    declare('auto_capture', True, 'Form a sample at every dwell (else only on capture).')
    declare('input_thread', True, 'Take the joint states and points on a thread that '
            "waits on their two subscriptions alone, not through the node's executor, "
            'which rebuilds its wait set from all of the node at each message (at kHz '
            'inputs, most of a core for the wake-ups alone: bench/README.md); false: '
            'through the executor (input_poll_hz > 0 overrides both).', read_only=True)
    declare('input_poll_hz', 0.0, 'Take the queued joint states and points at this rate '
            "(this node's clock) instead of at each message, from the node's executor: it "
            'adds up to 1/input_poll_hz to the latency; 0: at each message.', low=0.0,
            high=10000.0, read_only=True)
    declare('publish_rate_hz', 50.0, "Rate (this node's clock) of corrected_pose, "
            'corrected_pose_cov and nominal_pose, each for the newest joint state; 0: one '
            'of each for every joint state.', low=0.0, high=100000.0)
    default_dir = default_data_dir(robot_name)
    data_dir = Path(declare('data_dir', default_dir, 'Directory of the sample store and '
                            'the model (empty or default: $ROS_HOME/calib_ros, and its '
                            'subdirectory <robot name> for another robot than '
                            'roof_bolter).', read_only=True) or default_dir
                    ).expanduser().resolve()
    model_path = declare('model_path', '', 'Model file to load at start and to write '
                         '(empty: data_dir/model.json).', read_only=True)
    model_path = Path(model_path).expanduser().resolve() if model_path else \
        data_dir / 'model.json'
    declare('method', 'elga-relm', 'Calibration method (docs/cli.md says what each is); '
            'one that does not apply to the robot is refused.',
            choices=method_names(), check=method_refusal)
    declare('seed', 0, 'Seed of every random stage of a recalibration.', low=0)
    # The method settings, from their one table (the command line's options too).
    for setting in settings_table():
        declare(setting.name, setting.default, setting.description, low=setting.low,
                high=setting.high, choices=list(setting.choices) or None)
    declare('test_fraction', 0.2, 'Fraction of the poses held out for the test report.',
            low=0.01, high=0.9)
    declare('min_samples', 30, 'Fewest stored samples a recalibration accepts.', low=3)
    declare('pose_tolerance', POSE_TOLERANCE, 'Readings within this (rad or m) are one pose.',
            low=1e-6, high=1.0)
    defaults = HealthConfig()
    declare('health_window', defaults.window, 'Model health: the latest checks tested '
            'against the held-out errors (more where the held-out poses are too few for '
            'an ERROR to be possible); short, so that the verdict turns soon after a '
            'change.', low=1, high=1000)
    declare('health_min_checks', defaults.min_checks, 'Model health: fewest checks '
            'tested.', low=1, high=1000)
    declare('health_warn_alpha', defaults.warn_alpha, 'Model health: false-alarm '
            'probability of WARN "drifting" per test on an unchanged arm (the p-value '
            'threshold of the rank test).', low=1e-12, high=0.5)
    declare('health_error_alpha', defaults.error_alpha, 'Model health: false-alarm '
            'probability of ERROR "no longer holds" per test on an unchanged arm.',
            low=1e-12, high=0.5)
    declare('heal', 'off', 'Model health: heal a knocked arm by itself (auto) from its check '
            'dwells, once the verdict is ERROR and the update passes its test; off: only '
            'when calibrator/heal is called.', choices=list(HEAL_POLICIES))
    guidance = GuidanceConfig()
    declare('plan_criterion', guidance.criterion, 'Campaign guidance: the next pose is '
            'the one that most cuts the predicted held-out error (i-optimal) or most '
            "increases the information's log-determinant (d-optimal).",
            choices=list(CRITERIA))
    declare('plan_margin', guidance.margin, 'Campaign guidance: the share of each '
            "joint's range that the next pose keeps clear of its limits.", low=0.0,
            high=0.49, read_only=True)
    declare('plan_candidates', guidance.n_candidates, 'Campaign guidance: random '
            'candidate poses within the limits (drawn once, with seed).', low=1,
            high=1000000, read_only=True)
    declare('plan_prior_std', guidance.prior_std, 'Campaign guidance: what the geometric '
            'parameters may be off by before any pose (m or rad).', low=1e-9, high=10.0)
    declare('plan_noise_m', 0.0, 'Campaign guidance: the error per axis that a model of '
            "the parameters leaves (m); 0: the active model's held-out RMSE per axis, "
            'else 1 mm.', low=0.0, high=1.0)
    declare('plan_enough_fraction', guidance.enough_fraction, 'Campaign guidance: '
            '"enough" needs the next pose to cut the predicted held-out error by less '
            'than this share of it (the geometric parameters are known well below their '
            'noise).', low=1e-6, high=0.99)
    declare('plan_curve_window', guidance.curve_window, 'Campaign guidance: "enough" '
            "also needs the method's pose-disjoint CV error to have fallen by less than "
            'its standard error over this many poses (the learning curve is flat within '
            'its noise).', low=1, high=1000)
    declare('plan_learning_curve', True, 'Campaign guidance: measure that learning curve, '
            'a point at a time, in a background process at the lowest priority; false: no '
            'curve and no such process, and the campaign never says "enough" (a bag '
            'replayed in CI, a controller with no core to spare).', read_only=True)
    declare('markers_period_s', 5.0, 'Shortest time between two refreshes of '
            'calibrator/markers while samples or checks come in (it is refreshed at each '
            'recalibration too).', low=0.1, high=3600.0)
    declare('markers_residual_scale', 0.0, 'calibrator/markers: how many times longer '
            'a residual line is drawn than the residual (0: so that the RMS residual is '
            "drawn as 5 % of the points' extent).", low=0.0, high=1e6)
    return frame_id, data_dir, model_path


def pairing_config(get) -> PairingConfig:
    """Return the pairing's configuration of the parameters' values ``get(name)``."""
    return PairingConfig(**{name: get(name) for name in PAIRING_PARAMETERS})


def health_config_of(get) -> HealthConfig:
    """Return the model health's configuration of the parameters' values ``get(name)``."""
    values = {field: get(name) for name, field in HEALTH_PARAMETERS.items()}
    # A window below the fewest checks tested would never test: the window gives way.
    values['window'] = max(values['window'], values['min_checks'])
    return HealthConfig(**values, max_window=max(HealthConfig.max_window, values['window']))


def guidance_config(get, position_variance) -> GuidanceConfig:
    """
    Return the campaign guidance's configuration of the parameters' values ``get(name)``.

    Its noise is ``plan_noise_m``, else the active model's per-axis variances
    ``position_variance`` (3,) m^2 as one RMS, else :data:`PLAN_NOISE_DEFAULT_M`.
    """
    noise = get('plan_noise_m') or (float(np.sqrt(np.mean(position_variance)))
                                    if np.any(position_variance > 0) else PLAN_NOISE_DEFAULT_M)
    return GuidanceConfig(criterion=get('plan_criterion'), prior_std=get('plan_prior_std'),
                          noise_std=noise, margin=get('plan_margin'),
                          n_candidates=get('plan_candidates'),
                          enough_fraction=get('plan_enough_fraction'),
                          curve_window=get('plan_curve_window'),
                          min_samples=get('min_samples'), seed=get('seed'))


def method_settings_of(get) -> dict:
    """Return the method's keyword arguments of the parameters' values ``get(name)``."""
    return method_settings(get('method'), {setting.name: get(setting.name)
                                           for setting in settings_table()})
