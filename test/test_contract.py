# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Every method keeps the model contract; the named options are what the models offer."""

from pathlib import Path
import re

from calib_ros.errors import CalibRosError, ConfigError
from calib_ros.kinematics.poe import SerialArm
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.contract import (
    CalibrationModel, ChoosesCandidate, FlagsOutliers, HasPositionCovariance, HasResidualStage,
    IdentifiesSerialArm, NotFittedError, PlacesBase, ReportsIdentifiability, resolved)
from calib_ros.methods.registry import applicable_methods, make_method
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import model_document, model_from_document
import numpy as np
import pytest
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils import estimator_checks


def _campaign(robot_name):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(3)
    if robot_name == 'roof_bolter':
        twin = RoofBolterTwin(TwinConfig(seed=3))
        samples = twin.acquire(twin.plan_poses(40, rng), 1, rng)
        return robot, samples.readings, samples.measured
    twin = ArmTwin(ArmTwinConfig.for_arm(robot, seed=3))
    poses = twin.plan_poses(40, rng)
    return robot, poses, twin.measure(poses, rng)


#: A robot description file: the URDF of an 8-joint arm with a prismatic torso.
TORSO_URDF = Path(__file__).resolve().parents[1] / 'examples' / 'torso_arm' / 'torso_arm.urdf'

CASES = [(robot, method) for robot in ('roof_bolter', 'kuka_lbr_iiwa_7_r800')
         for method in applicable_methods(load_robot(robot))]
#: CASES, where the fit is auto's race (seconds each) in the heavy tier.
FITTED_CASES = [pytest.param(*case, marks=pytest.mark.heavy) if case[1] == 'auto' else case
                for case in CASES]


@pytest.mark.parametrize('robot_name', ['roof_bolter', 'kuka_lbr_iiwa_7_r800',
                                        str(TORSO_URDF)])
def test_a_robot_is_given_by_name_or_file_as_the_command_line_gives_it(robot_name):
    robot = load_robot(robot_name)
    assert applicable_methods(robot_name) == applicable_methods(robot)
    for method in applicable_methods(robot):
        by_name = make_method(method, robot_name)
        assert type(by_name) is type(make_method(method, robot)), method


@pytest.mark.parametrize('robot', ['no_such_robot', 5])
def test_what_is_no_robot_is_refused_by_every_entry_point(robot):
    from calib_ros.methods.auto import AutoCalibration
    joints = np.random.default_rng(0).uniform(-1.0, 1.0, (12, 6))
    for call in (lambda: applicable_methods(robot), lambda: make_method('lm', robot),
                 lambda: make_method('auto', robot),
                 lambda: AutoCalibration(robot).fit(joints, joints[:, :3]),
                 lambda: AutoCalibration(robot, candidates=('lm',)).fit(joints, joints[:, :3])):
        with pytest.raises(ConfigError, match=re.escape(repr(robot))):
            call()


@pytest.mark.parametrize('robot_name, method', FITTED_CASES)
def test_every_method_is_a_scikit_learn_estimator_that_clones_and_refits_alike(
        robot_name, method):
    robot, joints, measured = _campaign(robot_name)
    settings = {'cv_folds': 3, 'candidates': ('rigid', 'lm', 'adjoint-ridge')} \
        if method == 'auto' else {}
    model = make_method(method, robot, seed=0, **settings)
    assert isinstance(model, BaseEstimator)
    copy = clone(model)   # raises where a constructor changed what it was given
    params, copied = model.get_params(deep=False), copy.get_params(deep=False)
    assert type(copy) is type(model) and params.keys() == copied.keys()
    assert 'seed' in params and copied['seed'] == 0
    assert copy.set_params(seed=1) is copy and copy.seed == 1 and model.seed == 0
    copy.set_params(seed=0)
    np.testing.assert_array_equal(copy.fit(joints, measured).predict(joints),
                                  model.fit(joints, measured).predict(joints))
    with pytest.raises(NotFittedError):
        clone(model).predict(joints)   # a clone is unfitted, whatever the original


#: scikit-learn's estimator checks that apply to estimators of a robot's readings and points
#: (the rest feed 2-D features and 1-D targets, which are not samples of an arm).
ESTIMATOR_CHECKS = (estimator_checks.check_get_params_invariance,
                    estimator_checks.check_set_params,
                    estimator_checks.check_no_attributes_set_in_init,
                    estimator_checks.check_estimator_repr,
                    estimator_checks.check_parameters_default_constructible,
                    estimator_checks.check_do_not_raise_errors_in_init_or_set_params)


@pytest.mark.parametrize('robot_name, method', CASES)
@pytest.mark.parametrize('check', ESTIMATOR_CHECKS, ids=lambda check: check.__name__)
def test_every_method_passes_the_scikit_learn_checks_that_apply(robot_name, method, check):
    model = make_method(method, load_robot(robot_name), seed=0)
    check(type(model).__name__, model)


@pytest.mark.parametrize('robot_name, method', CASES)
def test_before_fit_every_method_says_it_is_not_fitted_as_scikit_learn_does(robot_name, method):
    robot = load_robot(robot_name)
    model = make_method(method, robot, seed=0)
    with pytest.raises(NotFittedError, match=f'{method}: not fitted; call fit') as caught:
        model.predict(np.zeros((2, robot.n_joints)))
    # What scikit-learn's own callers catch, and what every calib_ros caller catches.
    assert isinstance(caught.value, SklearnNotFittedError)
    assert isinstance(caught.value, CalibRosError)


@pytest.mark.parametrize('robot_name, method', FITTED_CASES)
def test_every_method_keeps_the_contract(robot_name, method):
    robot, joints, measured = _campaign(robot_name)
    settings = {'cv_folds': 3} if method == 'auto' else {}
    model = make_method(method, robot, seed=None, **settings)
    assert isinstance(model, CalibrationModel)
    assert model.fit(joints, measured) is model
    # A fit changes no constructor argument (random_state semantics): the seed it drew is
    # seed_, and the one drawn again from the model file.
    assert model.seed is None
    assert (model.seed_ is None) == (method == 'rigid')
    # auto goes by the name of the method it chose (and saves as it).
    assert model.method == (resolved(model).method if method == 'auto' else method)
    assert model.kinematics is not None
    for predicted in (model.predict(joints), model.predict_nominal(joints),
                      model.predict_geometric(joints)):
        assert predicted.shape == (len(joints), 3) and np.all(np.isfinite(predicted))
    assert isinstance(model.to_dict(), dict)
    chosen = resolved(model)
    assert isinstance(chosen, CalibrationModel)
    # auto, and auto alone, chooses: it predicts as the candidate it chose.
    assert isinstance(model, ChoosesCandidate) == (method == 'auto')
    if method == 'auto':
        assert chosen is model.chosen_ and chosen is not model
        np.testing.assert_allclose(model.predict(joints), chosen.predict(joints))
    else:
        assert chosen is model
    if isinstance(chosen, HasPositionCovariance):
        covariance = chosen.position_covariance(joints[:5])
        assert covariance.shape == (5, 3, 3)
        assert np.all(np.linalg.eigvalsh(covariance) >= -1e-18)
    if isinstance(chosen, PlacesBase) and chosen.base_ is not None:
        assert chosen.base_.rotation.shape == (3, 3)
    if isinstance(chosen, HasResidualStage):
        weight = chosen.residual_weight(joints)
        assert weight.shape == (len(joints),) and np.all((weight >= 0) & (weight <= 1))
        assert chosen.has_residual() or not weight.any()
    if isinstance(chosen, FlagsOutliers):
        assert np.all((0 <= chosen.outliers_) & (chosen.outliers_ < len(joints)))
    if isinstance(chosen, ReportsIdentifiability):
        analysis = chosen.identifiability()
        assert analysis is None or isinstance(analysis.to_dict(), dict)
    # Every model of a serial arm's POE form gives its geometry (export-urdf's contract); the
    # roof bolter's Appendix-A methods have none.
    assert isinstance(chosen, IdentifiesSerialArm) == isinstance(chosen.kinematics, SerialArm)
    if isinstance(chosen, IdentifiesSerialArm):
        assert chosen.identified_arm_.n_joints == len(joints[0])
    # A stage gate says what it kept one way, whatever the method: the stages, from the base.
    gate = getattr(chosen, 'stage_cv_', None)
    if gate is not None:
        assert isinstance(gate['kept'], list) and gate['kept'][0] in ('rigid', 'nominal')
        assert all(isinstance(stage, str) for stage in gate['kept'])
        assert model_from_document(model_document(chosen, Dataset(
            np.arange(len(joints)) * 1e9, joints, measured, robot.joint_names,
            robot.joint_types), {}), robot).stage_cv_['kept'] == gate['kept']


#: A probe of a fitted attribute (trailing underscore) of another object than ``self``.
PROBE = re.compile(r"(?:getattr|hasattr)\((?!self\b)[^,()]*,\s*'[A-Za-z_]*_'")


def test_no_caller_probes_a_model_for_its_fitted_attributes():
    package = Path(__file__).resolve().parents[1] / 'calib_ros'
    probes = [f'{path.relative_to(package)}:{number}: {line.strip()}'
              for path in sorted(package.rglob('*.py'))
              for number, line in enumerate(path.read_text(encoding='utf-8').splitlines(), 1)
              if PROBE.search(line)]
    assert not probes, probes
    # The pattern finds what it must.
    assert PROBE.search("arm = getattr(chosen, 'identified_arm_', None)")
    assert not PROBE.search("if not hasattr(self, 'base_'):")
