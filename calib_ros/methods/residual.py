# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The residual stage of the least-squares methods: a RELM chosen by pose-disjoint CV, or none.

It learns what the geometric model leaves, ``E = measured - geometric``, is tuned over
:data:`RESIDUAL_GRID` by cross-validation over whole poses, is kept only where it beats the
geometric model there, and fades out beyond the range it was trained on.
"""

from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.extrapolation import range_weight
from calib_ros.methods.joint_space import (
    joint_jacobian, JointCorrection, JointGaussianProcess, ridge_solutions)
from calib_ros.methods.relm import relm_from_dict, relm_to_dict, RELMRegressor
from calib_ros.methods.selection import (
    extrapolation_folds, held_out_by_pose, pose_folds, vetoes)
import numpy as np

#: Residual-stage candidates tried by cross-validation (besides none): RELMs on these
#: inputs, and joint-space corrections
#: (:class:`~calib_ros.methods.joint_space.JointCorrection`).
RESIDUAL_GRID = {'n_hidden': (50, 140, 300), 'alpha': (0.1, 1.0, 10.0),
                 'inputs': ('position', 'joints', 'position+joints')}
#: The joint-space corrections' grid: knots per joint, periods (m) of the prismatic joints'
#: periodic features (None: splines only), and ridge penalties (per unit-variance column).
JOINT_GRID = {'n_knots': (4, 8), 'period': (None, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5),
              'alpha': (1e-6, 1e-4, 1e-2, 1.0)}
#: A Gaussian process on the joints is a candidate up to this many training samples (its
#: fit grows as the cube of them; on small data sets its smoothness prior pays).
GP_MAX_SAMPLES = 200


def relm_features(geometric, joints, inputs) -> np.ndarray:
    """Return a residual RELM's inputs: the geometric position, the joints, or both."""
    if inputs == 'position':
        return geometric
    if inputs == 'joints':
        return joints
    if inputs == 'position+joints':
        return np.concatenate((geometric, joints), axis=1)
    raise KeyError(inputs)


def relm_width(inputs, n_joints) -> int:
    """Return how many inputs a residual RELM on ``inputs`` has, for its model file."""
    return relm_features(np.zeros((1, 3)), np.zeros((1, n_joints)), inputs).shape[1]


def _rms(stacked) -> float:
    return float(np.sqrt(np.sum(stacked ** 2) / len(stacked)))


def _residual_label(row) -> str:
    """Return how the residual stage's figures name a candidate of ``residual_cv_``."""
    if row['inputs'] in ('gaussian-process', 'joint-correction'):
        return row['inputs']
    return f'relm on {row["inputs"]}'


class ResidualStage:
    """
    Mixin of a method with a geometric model and a CV-chosen RELM residual stage.

    The method provides ``predict_geometric``, ``kinematics``, ``cv_folds`` and ``seed_``
    (the seed of the fit); after :meth:`_choose_residual` it has ``relm_`` (None: no residual
    stage) and ``residual_cv_`` (every configuration's CV RMSE, m, none first).
    """

    # At most one residual model is kept; None: not that one.
    relm_ = None
    joint_correction_ = None
    gaussian_process_ = None
    # The figures beyond the trained ranges of the candidates judged there (None: none were).
    residual_beyond_ = None

    def has_residual(self) -> bool:
        """Return whether a residual stage was kept (RELM, joint correction or GP)."""
        return self.relm_ is not None or self.joint_correction_ is not None or \
            self.gaussian_process_ is not None

    def _choose_residual(self, joints, geometric, residual, sessions=None):
        """
        Choose the residual stage: the best of each kind by pose-disjoint CV, or none.

        The kinds (RELMs on :data:`RESIDUAL_GRID`, joint corrections on :data:`JOINT_GRID`,
        a Gaussian process on small data sets) are ranked by their CV RMSE with none among
        them; the best that is not clearly worse than none beyond the trained ranges
        (:meth:`_judge_beyond_range`) is kept.
        """
        self.relm_, self.joint_correction_, self.residual_cv_ = None, None, []
        self.gaussian_process_, self.residual_beyond_ = None, None
        # Folds of whole poses: repeated visits of a pose in both the training and the
        # validation part would reward a residual model for learning that pose's errors.
        folds = pose_folds(joints, self.cv_folds, fewer=True)
        if not folds:
            return
        unexplained = np.vstack([residual[test] for _, test in folds])
        none = {'inputs': None, 'cv_rmse': _rms(unexplained)}
        best = dict(none)
        self.residual_cv_ = [dict(best)]
        alphas = RESIDUAL_GRID['alpha']
        for inputs in RESIDUAL_GRID['inputs']:
            features = relm_features(geometric, joints, inputs)
            for n_hidden in RESIDUAL_GRID['n_hidden']:
                # One hidden layer per fold serves every penalty (RELMRegressor.fit_alphas).
                errors = [[] for _ in alphas]
                for train, test in folds:
                    relms = RELMRegressor(n_hidden, random_state=self.seed_ % 2 ** 32).fit_alphas(
                        features[train], residual[train], alphas)
                    for error, relm in zip(errors, relms):
                        error.append(residual[test] - relm.predict_unchecked(features[test]))
                for alpha, error in zip(alphas, errors):
                    row = {'inputs': inputs, 'n_hidden': n_hidden, 'alpha': alpha,
                           'cv_rmse': _rms(np.vstack(error))}
                    self.residual_cv_.append(row)
                    if row['cv_rmse'] < best['cv_rmse']:
                        best = row
        joint_best = self._joint_corrections(joints, residual, folds)
        gp_row = self._gaussian_process_row(joints, residual, folds)
        ranked = sorted((row for row in (best, joint_best, gp_row)
                         if row is not None and row['inputs'] is not None
                         and row['cv_rmse'] < none['cv_rmse']), key=lambda row: row['cv_rmse'])
        chosen = self._judge_beyond_range(ranked, joints, geometric, residual, sessions)
        if chosen is None:
            return
        if chosen['inputs'] == 'gaussian-process':
            self.gaussian_process_ = JointGaussianProcess().fit(joints, residual)
            return
        if chosen['inputs'] == 'joint-correction':
            correction, design = chosen['fitted']
            self.joint_correction_ = correction.fit_coefficients(design, residual)
            self.joint_correction_.readings = joints
            return
        best = chosen
        self.relm_inputs_ = best['inputs']
        features = relm_features(geometric, joints, best['inputs'])
        self.relm_ = RELMRegressor(best['n_hidden'], best['alpha'],
                                   random_state=self.seed_ % 2 ** 32).fit(features, residual)
        self.input_low_, self.input_high_ = features.min(axis=0), features.max(axis=0)

    def _judge_beyond_range(self, ranked, joints, geometric, residual, sessions):
        """
        Return the first of ``ranked`` not clearly worse than none beyond the trained ranges.

        On each extrapolation fold (:func:`~calib_ros.methods.selection.extrapolation_folds`)
        a candidate is fitted again on the fold's training poses, with its settings, and
        corrects its test poses as :meth:`_with_residual` does: faded beyond the fold's
        training range, on the geometric model of all the poses (the same for both, to first
        order through its joint Jacobian for a joint correction). A candidate that
        :func:`~calib_ros.methods.selection.vetoes` names against none is passed over;
        ``residual_beyond_`` holds the figures of those judged (m). None: none is kept.
        """
        folds = extrapolation_folds(joints, sessions)
        if not ranked or not folds:
            return ranked[0] if ranked else None
        jacobian = None
        without = [np.sum(residual[test] ** 2, axis=1) for _, test in folds]
        n_tested = sum(len(test) for _, test in folds)

        def figures(squared):
            errors = held_out_by_pose(squared, joints, folds)
            return float(np.sqrt(np.sum(errors) / n_tested)), errors

        judged = {'none': figures(without)}
        self.residual_beyond_ = {'folds': len(folds), 'none': judged['none'][0]}
        for row in ranked:
            if row['inputs'] == 'joint-correction' and jacobian is None:
                jacobian = joint_jacobian(self.predict_geometric, joints)
            squared = [np.sum((residual[test] - self._refit_correction(
                row, joints, geometric, residual, jacobian, train, test)) ** 2, axis=1)
                for train, test in folds]
            label = _residual_label(row)
            judged[label] = figures(squared)
            self.residual_beyond_[label] = judged[label][0]
            if label not in vetoes(judged, geometric=('none',)):
                self.residual_beyond_['kept'] = label
                return row
            self.residual_beyond_.setdefault('vetoed', []).append(label)
        return None

    def _beyond_range_ratio(self) -> float:
        """
        Return what the kept residual stage makes of the geometry's error beyond the ranges.

        Its figure over none's on the range folds (:meth:`_judge_beyond_range`, both on the
        geometry of all the poses); 1 without a residual stage or without the folds.
        """
        beyond = self.residual_beyond_
        if not beyond or not beyond.get('kept') or not beyond['none']:
            return 1.0
        return beyond[beyond['kept']] / beyond['none']

    def _refit_correction(self, row, joints, geometric, residual, jacobian, train, test):
        """Return candidate ``row``'s correction (n_test, 3) of ``test``, fitted on ``train``."""
        low, high = joints[train].min(axis=0), joints[train].max(axis=0)
        if row['inputs'] == 'gaussian-process':
            process = JointGaussianProcess().fit(joints[train], residual[train])
            return range_weight(joints[test], low, high)[:, None] * process.predict(
                joints[test])
        if row['inputs'] == 'joint-correction':
            prismatic = np.array([kind == 'prismatic' for kind in self.kinematics.joint_types])
            correction = JointCorrection(row['n_knots'], row['period'], row['alpha'], low,
                                         high, prismatic)
            correction.fit_coefficients(correction.design(joints[train], jacobian[train]),
                                        residual[train])
            delta = range_weight(joints[test], low, high)[:, None] * correction.delta(
                joints[test])
            return np.einsum('nkj,nj->nk', jacobian[test], delta)
        features = relm_features(geometric, joints, row['inputs'])
        relm = RELMRegressor(row['n_hidden'], row['alpha'],
                             random_state=self.seed_ % 2 ** 32).fit(features[train],
                                                                    residual[train])
        weight = range_weight(features[test], features[train].min(axis=0),
                              features[train].max(axis=0))
        return weight[:, None] * relm.predict_unchecked(features[test])

    def _gaussian_process_row(self, joints, residual, folds):
        """Add the Gaussian process's CV row on a small data set; return it, or None."""
        if len(joints) > GP_MAX_SAMPLES:
            return None
        errors = [residual[test] - JointGaussianProcess().fit(joints[train], residual[train])
                  .predict(joints[test]) for train, test in folds]
        row = {'inputs': 'gaussian-process', 'cv_rmse': _rms(np.vstack(errors))}
        self.residual_cv_.append(row)
        return row

    def _joint_corrections(self, joints, residual, folds):
        """Add the joint corrections' CV rows to ``residual_cv_``; return the best, or None."""
        jacobian = joint_jacobian(self.predict_geometric, joints)
        prismatic = np.array([kind == 'prismatic' for kind in self.kinematics.joint_types])
        periods = JOINT_GRID['period'] if prismatic.any() else (None,)
        low, high = joints.min(axis=0), joints.max(axis=0)
        best = None
        for n_knots in JOINT_GRID['n_knots']:
            for period in periods:
                correction = JointCorrection(n_knots, period, 0.0, low, high, prismatic)
                design = correction.design(joints, jacobian)
                target = residual.reshape(-1)
                gram, moment = design.T @ design, design.T @ target
                errors = [[] for _ in JOINT_GRID['alpha']]
                for _, test in folds:
                    test_rows = (3 * test[:, None] + np.arange(3)).reshape(-1)
                    held = design[test_rows]
                    solutions = ridge_solutions(
                        gram - held.T @ held, moment - held.T @ target[test_rows],
                        len(target) - len(test_rows), JOINT_GRID['alpha'])
                    for error, coef in zip(errors, solutions):
                        error.append((residual[test].reshape(-1) - design[test_rows] @ coef)
                                     .reshape(-1, 3))
                for alpha, error in zip(JOINT_GRID['alpha'], errors):
                    row = {'inputs': 'joint-correction', 'n_knots': n_knots, 'period': period,
                           'alpha': alpha, 'cv_rmse': _rms(np.vstack(error))}
                    self.residual_cv_.append(row)
                    if best is None or row['cv_rmse'] < best['cv_rmse']:
                        best = dict(row, fitted=(JointCorrection(
                            n_knots, period, alpha, low, high, prismatic), design))
        return best

    def residual_weight(self, joints) -> np.ndarray:
        """
        Return the weight (N,) of the residual correction: 1 inside the training range.

        It falls linearly to 0 within ``FADE_FRACTION`` of the range beyond it, so a
        learned correction never extrapolates; 0 everywhere without a residual stage.
        """
        joints = check_joints(joints, self.kinematics.n_joints)
        correction = self.joint_correction_
        if correction is not None:
            return range_weight(joints, correction.low, correction.high)
        process = self.gaussian_process_
        if process is not None:
            return range_weight(joints, process.joints_.min(axis=0), process.joints_.max(axis=0))
        if self.relm_ is None:
            return np.zeros(len(joints))
        features = relm_features(self.predict_geometric(joints), joints, self.relm_inputs_)
        return range_weight(features, self.input_low_, self.input_high_)

    def _with_residual(self, joints) -> np.ndarray:
        """Return the geometric model's points plus the faded residual correction."""
        correction = self.joint_correction_
        if correction is not None:
            # p = FK(q + dq(q)), through the geometric model itself: its one pass.
            weight = range_weight(joints, correction.low, correction.high)
            return self.predict_geometric(joints + weight[:, None] * correction.delta(joints))
        geometric = self.predict_geometric(joints)
        process = self.gaussian_process_
        if process is not None:
            return geometric + self.residual_weight(joints)[:, None] * process.predict(joints)
        if self.relm_ is None:
            return geometric
        # The weight of residual_weight(), from the features at hand: one kinematics pass.
        features = relm_features(geometric, joints, self.relm_inputs_)
        weight = range_weight(features, self.input_low_, self.input_high_)
        return geometric + weight[:, None] * self.relm_.predict_unchecked(features)

    def _with_unexplained(self, geometric, joints, training_rmse) -> np.ndarray:
        """
        Return the covariance ``geometric`` (N, 3, 3) m^2 plus what no parameter explains.

        A Gaussian process gives its own predictive variance at each pose; otherwise the
        residual stage's CV RMSE (``training_rmse`` without one) is split evenly over the axes.
        """
        process = self.gaussian_process_
        if process is not None:
            variance = process.predict(joints, return_std=True)[1] ** 2
            return geometric + variance[:, :, None] * np.eye(3)
        chosen = min(self.residual_cv_, key=lambda row: row['cv_rmse'], default=None)
        unexplained = chosen['cv_rmse'] if chosen else training_rmse
        return geometric + np.eye(3) * unexplained ** 2 / 3.0

    def _residual_state(self) -> dict:
        """Return the residual stage's part of the model file."""
        correction = self.joint_correction_
        judged = {'residual_cv': self.residual_cv_, 'residual_beyond': self.residual_beyond_}
        if correction is not None:
            return {**judged, 'residual': {**correction.to_dict(),
                                           'readings': correction.readings.tolist()}}
        if self.gaussian_process_ is not None:
            return {**judged, 'residual': self.gaussian_process_.to_dict()}
        return {**judged,
                'residual': None if self.relm_ is None else {
                    'type': 'relm', 'inputs': self.relm_inputs_,
                    'input_low': self.input_low_.tolist(),
                    'input_high': self.input_high_.tolist(), **relm_to_dict(self.relm_)}}

    def _read_residual_state(self, state):
        """Set the residual stage from :meth:`_residual_state` output (KeyError if bad)."""
        self.residual_cv_ = list(state['residual_cv'])
        self.residual_beyond_ = state['residual_beyond']
        residual = state['residual']
        self.relm_, self.joint_correction_, self.gaussian_process_ = None, None, None
        if residual is not None and residual.get('type') == 'gaussian-process':
            self.gaussian_process_ = JointGaussianProcess.from_dict(residual)
        elif residual is not None and residual.get('type') == 'joint-correction':
            self.joint_correction_ = JointCorrection.from_dict(residual)
            self.joint_correction_.readings = np.asarray(residual['readings'], dtype=float)
        elif residual is not None:
            self.relm_inputs_ = residual['inputs']
            self.relm_ = relm_from_dict(
                residual, relm_width(self.relm_inputs_, self.kinematics.n_joints))
            self.input_low_ = np.asarray(residual['input_low'], dtype=float)
            self.input_high_ = np.asarray(residual['input_high'], dtype=float)
