# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The residual stage of the least-squares methods: a RELM chosen by pose-disjoint CV, or none.

It learns what the geometric model leaves, ``E = measured - geometric``, is tuned over
:data:`RESIDUAL_GRID` by cross-validation over whole poses, is kept only where it beats the
geometric model there, and fades out beyond the range it was trained on.
"""

from calib_ros.core.dataset import group_poses
from calib_ros.core.extrapolation import range_weight
from calib_ros.core.kinematics import check_joints
from calib_ros.core.relm import relm_from_dict, relm_to_dict, RELMRegressor
import numpy as np
from sklearn.model_selection import GroupKFold

#: Residual-stage candidates tried by cross-validation (besides none).
RESIDUAL_GRID = {'n_hidden': (50, 140, 300), 'alpha': (0.1, 1.0, 10.0),
                 'inputs': ('position', 'joints', 'position+joints')}


def relm_features(geometric, joints, inputs) -> np.ndarray:
    """Return a residual RELM's inputs: the geometric position, the joints, or both."""
    return {'position': lambda: geometric, 'joints': lambda: joints,
            'position+joints': lambda: np.hstack([geometric, joints])}[inputs]()


def relm_width(inputs, n_joints) -> int:
    """Return how many inputs a residual RELM on ``inputs`` has, for its model file."""
    return relm_features(np.zeros((1, 3)), np.zeros((1, n_joints)), inputs).shape[1]


def _rms(stacked) -> float:
    return float(np.sqrt(np.sum(stacked ** 2) / len(stacked)))


class ResidualStage:
    """
    Mixin of a method with a geometric model and a CV-chosen RELM residual stage.

    The method provides ``predict_geometric``, ``kinematics``, ``cv_folds`` and ``seed``;
    after :meth:`_choose_residual` it has ``relm_`` (None: no residual stage) and
    ``residual_cv_`` (every configuration's CV RMSE, m, none first).
    """

    def _choose_residual(self, joints, geometric, residual):
        self.relm_, self.residual_cv_ = None, []
        # Folds of whole poses: repeated visits of a pose in both the training and the
        # validation part would reward a residual model for learning that pose's errors.
        groups = group_poses(joints)
        n_splits = min(self.cv_folds, len(np.unique(groups)))
        if n_splits < 2:
            return
        folds = list(GroupKFold(n_splits).split(joints, groups=groups))
        unexplained = np.vstack([residual[test] for _, test in folds])
        best = {'inputs': None, 'cv_rmse': _rms(unexplained)}
        self.residual_cv_ = [dict(best)]
        alphas = RESIDUAL_GRID['alpha']
        for inputs in RESIDUAL_GRID['inputs']:
            features = relm_features(geometric, joints, inputs)
            for n_hidden in RESIDUAL_GRID['n_hidden']:
                # One hidden layer per fold serves every penalty (RELMRegressor.fit_alphas).
                errors = [[] for _ in alphas]
                for train, test in folds:
                    relms = RELMRegressor(n_hidden, random_state=self.seed % 2 ** 32).fit_alphas(
                        features[train], residual[train], alphas)
                    for error, relm in zip(errors, relms):
                        error.append(residual[test] - relm.predict_unchecked(features[test]))
                for alpha, error in zip(alphas, errors):
                    row = {'inputs': inputs, 'n_hidden': n_hidden, 'alpha': alpha,
                           'cv_rmse': _rms(np.vstack(error))}
                    self.residual_cv_.append(row)
                    if row['cv_rmse'] < best['cv_rmse']:
                        best = row
        if best['inputs'] is None:
            return
        self.relm_inputs_ = best['inputs']
        features = relm_features(geometric, joints, best['inputs'])
        self.relm_ = RELMRegressor(best['n_hidden'], best['alpha'],
                                   random_state=self.seed % 2 ** 32).fit(features, residual)
        self.input_low_, self.input_high_ = features.min(axis=0), features.max(axis=0)

    def residual_weight(self, joints) -> np.ndarray:
        """
        Return the weight (N,) of the residual correction: 1 inside the training range.

        It falls linearly to 0 within ``FADE_FRACTION`` of the range beyond it, so a
        learned correction never extrapolates; 0 everywhere without a residual stage.
        """
        joints = check_joints(joints, self.kinematics.n_joints)
        if self.relm_ is None:
            return np.zeros(len(joints))
        features = relm_features(self.predict_geometric(joints), joints, self.relm_inputs_)
        return range_weight(features, self.input_low_, self.input_high_)

    def _with_residual(self, joints, geometric) -> np.ndarray:
        """Return ``geometric`` plus the faded residual correction at ``joints``."""
        if self.relm_ is None:
            return geometric
        # The weight of residual_weight(), from the features at hand: one kinematics pass.
        features = relm_features(geometric, joints, self.relm_inputs_)
        weight = range_weight(features, self.input_low_, self.input_high_)
        return geometric + weight[:, None] * self.relm_.predict_unchecked(features)

    def _unexplained_rmse(self, training_rmse) -> float:
        """Return the error no parameter explains: the residual stage's CV RMSE, if any."""
        chosen = min(self.residual_cv_, key=lambda row: row['cv_rmse'], default=None)
        return chosen['cv_rmse'] if chosen else training_rmse

    def _residual_state(self) -> dict:
        """Return the residual stage's part of the model file."""
        return {'residual_cv': self.residual_cv_,
                'residual': None if self.relm_ is None else {
                    'type': 'relm', 'inputs': self.relm_inputs_,
                    'input_low': self.input_low_.tolist(),
                    'input_high': self.input_high_.tolist(), **relm_to_dict(self.relm_)}}

    def _read_residual_state(self, state):
        """Set the residual stage from :meth:`_residual_state` output (KeyError if bad)."""
        self.residual_cv_ = list(state['residual_cv'])
        residual = state['residual']
        self.relm_ = None
        if residual is not None:
            self.relm_inputs_ = residual['inputs']
            self.relm_ = relm_from_dict(
                residual, relm_width(self.relm_inputs_, self.kinematics.n_joints))
            self.input_low_ = np.asarray(residual['input_low'], dtype=float)
            self.input_high_ = np.asarray(residual['input_high'], dtype=float)
