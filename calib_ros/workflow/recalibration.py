# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A calibration campaign's recalibration: group samples by pose, hold out poses, fit, report.

This is what the calibrator node's ``recalibrate`` service and the headless bag replay run on
the stored samples; it imports no ROS.
"""

from dataclasses import dataclass
import hashlib

from calib_ros.errors import CalibrationError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.methods.registry import (
    evaluate_model, identifiability_of, make_method, spec_of)
from calib_ros.methods.selection import group_poses, POSE_TOLERANCE, session_labels
from calib_ros.workflow.dataset import coverage_warnings, Dataset
from calib_ros.workflow.health import pose_errors
from calib_ros.workflow.learning_curve import curve_point, CurvePoint
from calib_ros.workflow.model_io import dumps, model_document, model_from_document
from calib_ros.workflow.reach import campaign_reach, measured_beyond, reach_warning
import numpy as np
from threadpoolctl import threadpool_limits


#: Relative difference of two held-out RMSEs below which they count as the same.
SAME_RMSE = 1e-9


def split_by_pose(labels, test_fraction: float, seed) -> tuple:
    """Return (train_rows, test_rows): whole poses held out, at least one each side."""
    poses = np.unique(labels)
    if len(poses) < 2:
        raise CalibrationError(f'all samples are at {len(poses)} pose; a test split by pose '
                               'needs at least 2 distinct poses')
    n_test = int(np.clip(round(test_fraction * len(poses)), 1, len(poses) - 1))
    test_poses = np.random.default_rng(seed).permutation(poses)[:n_test]
    test = np.isin(labels, test_poses)
    return np.flatnonzero(~test), np.flatnonzero(test)


@dataclass
class Recalibration:
    """A fitted model, its model-file document, the held-out report and samples."""

    model: object
    document: dict
    report: dict
    model_id: str
    test: Dataset
    test_rows: np.ndarray


def model_id_of(document: dict) -> str:
    """Return a short id of a model document: method and the hash of its content."""
    digest = hashlib.sha256(dumps(document).encode('utf-8')).hexdigest()[:12]
    return f'{document["method"]}-{digest}'


def recalibrate(dataset: Dataset, method: str = 'elga-relm', settings: dict = None,
                test_fraction: float = 0.2, seed: int = 0, min_samples: int = 30,
                pose_tolerance: float = POSE_TOLERANCE, incumbent=None,
                robot=None) -> Recalibration:
    """
    Fit ``method`` for ``robot`` on the training poses of ``dataset``; report on the others.

    The samples' stamps tell their sessions (:func:`~calib_ros.methods.selection.
    session_labels`), which the method's gates hold out in turn where there are several. The
    report's ``warnings`` say where the data is degenerate: joints the training poses barely
    move, what a least-squares fit found it cannot identify, and the parts of the joints'
    ranges the campaign left out with the model's predicted error there
    (``beyond_campaign``, :mod:`calib_ros.workflow.reach`; also in the model document). With an
    ``incumbent`` (the active model), the report also holds its errors on the same held-out
    poses (``incumbent_after``) and whether the new model is at least as good
    (``better_than_incumbent``). It always holds the rigid fit's (``rigid_after``: the base and
    target fitted as the method fits them, else the nominal model) and whether the new model
    is at least as good (``better_than_rigid``). Raises CalibrationError (with the reason) for
    too few samples or poses.
    """
    if len(dataset) < min_samples:
        raise CalibrationError(f'{len(dataset)} samples stored; recalibration needs at least '
                               f'{min_samples}')
    labels = group_poses(dataset.joints, pose_tolerance)
    train_rows, test_rows = split_by_pose(labels, test_fraction, seed)
    train, test = dataset.subset(train_rows), dataset.subset(test_rows)
    sessions = session_labels(train.stamps)

    def fit(joints, positions, sessions):
        return make_method(method, robot, seed=seed, **(settings or {})).fit(
            joints, positions, sessions)

    model = fit(train.joints, train.positions, sessions)

    training = evaluate_model(model, train)
    held_out = evaluate_model(model, test)
    document = model_document(model, train, {**training, 'split': 'pose'})
    # What the model's checks in operation are compared with (calib_ros.workflow.health).
    document['validation'] = {'split': 'pose', 'pose_errors_m': pose_errors(
        test.positions - model.predict(test.joints), labels[test_rows]).tolist()}
    kinematics = model.kinematics
    document['beyond_campaign'] = campaign_reach(
        fit, train.joints, train.positions, kinematics.joint_names, kinematics.joint_types,
        kinematics.joint_limits, sessions, predicted_rmse=measured_beyond(model))
    model_id = model_id_of(document)
    report = {**held_out, 'split': 'pose', 'method': method, 'model_id': model_id,
              'n_samples': len(dataset), 'n_train': len(train), 'n_test': len(test),
              'n_poses': int(len(np.unique(labels))),
              'n_test_poses': int(len(np.unique(labels[test_rows]))),
              'n_sessions': int(len(np.unique(sessions))),
              'beyond_campaign': document['beyond_campaign'],
              'warnings': data_warnings(model, train.joints)}
    reach = reach_warning(document['beyond_campaign'], held_out['after']['rmse_total'])
    if reach:
        report['warnings'].append(reach)
    # Do no harm: the bottom stage, fitted on the same poses, is the bar on the same test.
    rigid_after = held_out['after'] if method == 'rigid' else evaluate_model(
        make_method('rigid', robot, **rigid_settings(method, settings or {})).fit(
            train.joints, train.positions), test)['after']
    report['rigid_after'] = rigid_after
    # A model that falls back to the nominal arm predicts what the rigid fit does, computed
    # another way: equal up to rounding counts as equal.
    report['better_than_rigid'] = bool(
        held_out['after']['rmse_total'] <= rigid_after['rmse_total'] * (1.0 + SAME_RMSE))
    if incumbent is not None:
        incumbent_after = evaluate_model(incumbent, test)['after']
        report['incumbent_after'] = incumbent_after
        report['better_than_incumbent'] = bool(
            held_out['after']['rmse_total'] <= incumbent_after['rmse_total'])
    return Recalibration(model, document, report, model_id, test, test_rows)


def rigid_settings(method, settings) -> dict:
    """Return the rigid fit that ``method`` with ``settings`` must beat: what it places."""
    estimate_base = bool(settings.get('estimate_base', False))
    # The least-squares methods of the roof bolter fit the target's offset with the base.
    estimate_tool = bool(settings.get('estimate_tool', False)) or (
        estimate_base and spec_of(method).tool_with_base)
    return {'estimate_base': estimate_base, 'estimate_tool': estimate_tool}


def data_warnings(model, joints) -> list:
    """Return the coverage warnings of ``joints`` and the model's identifiability warnings."""
    robot = model.kinematics
    analysis = identifiability_of(model)
    identifiability = [] if analysis is None else list(analysis.warnings)
    return coverage_warnings(joints, robot.joint_names, robot.joint_types,
                             robot.joint_limits) + identifiability


def recalibrate_detached(stamps, joints, positions, incumbent_document=None, robot=None,
                         **kwargs) -> tuple:
    """
    Run :func:`recalibrate` on plain arrays; return (document, report, model_id, test rows).

    For a worker process: the arguments and the result are plain data (and the robot), the
    incumbent comes as its model document, and the caller rebuilds the model from the
    returned document. ``test rows`` index the held-out samples, for :func:`write_report_of`.
    """
    robot = robot if robot is not None else RoofBolterKinematics()
    incumbent = None if incumbent_document is None else \
        model_from_document(incumbent_document, robot)
    dataset = Dataset(stamps, joints, positions, robot.joint_names, robot.joint_types)
    # Small matrices: BLAS threads would only contend for the cores.
    with threadpool_limits(limits=1, user_api='blas'):
        result = recalibrate(dataset, incumbent=incumbent, robot=robot, **kwargs)
    return result.document, result.report, result.model_id, result.test_rows


def curve_point_detached(joints, positions, n_poses, robot, method, settings=None, seed=0,
                         pose_tolerance=POSE_TOLERANCE) -> CurvePoint:
    """
    Return ``method``'s learning-curve point at the first ``n_poses`` poses (for a worker).

    The method is built as :func:`recalibrate` builds it (``settings``, ``seed``), and
    cross-validated on those poses' samples
    (:func:`calib_ros.workflow.learning_curve.curve_point`).
    """
    def fit(train_joints, train_positions):
        return make_method(method, robot, seed=seed, **(settings or {})).fit(
            train_joints, train_positions)

    with threadpool_limits(limits=1, user_api='blas'):
        return curve_point(fit, joints, positions, n_poses, seed, pose_tolerance)
