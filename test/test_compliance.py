# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The joint compliance stage of lm: an arm that sags under its links' weights."""

from dataclasses import replace
import json
from pathlib import Path

from calib_ros.cli import main
from calib_ros.kinematics.compliance import JointCompliance
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method
from calib_ros.workflow.dataset import Dataset
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
IRB120 = ROOT / 'examples' / 'abb_irb120' / 'irb120.yaml'
STEP = 1e-6


def with_geometric_errors(arm, rng):
    """Return ``arm`` with constant errors of about 1 mm and 1 mrad on every joint and the tool."""
    twists, g_st0 = arm.with_errors(rng.normal(0.0, 1e-3, 6 * (arm.n_joints + 1)))
    return replace(arm, twists=twists, g_st0=g_st0)


def potential_energy(arm, joints, masses, centres):
    """Return sum m_k g h_k (J per (m/s^2)): each link's centre height, from FK alone."""
    energy = np.zeros(len(joints))
    products = arm.running_products(joints)
    for link, (mass, centre) in enumerate(zip(masses, centres)):
        # The link after joint k moves with the running product of joints 1..k.
        frames = products[link + 1]
        energy += mass * (frames[:, :3, :3] @ centre + frames[:, :3, 3])[:, 2]
    return energy


def sagging_joints(arm, joints, masses, centres, stiffness):
    """Return q + tau / K, the torques by virtual work (-dV/dq), not by the model's moments."""
    torque = np.zeros(joints.shape)
    for index in range(arm.n_joints):
        step = np.zeros(arm.n_joints)
        step[index] = STEP
        torque[:, index] = -(potential_energy(arm, joints + step, masses, centres)
                             - potential_energy(arm, joints - step, masses, centres)) / (2 * STEP)
    return joints + torque / stiffness


@pytest.fixture(scope='module')
def sagging_arm():
    """Return an IRB120 with geometric errors, 1-6 kg links off their axes, soft joints."""
    arm = load_robot(IRB120)
    rng = np.random.default_rng(11)
    masses = rng.uniform(1.0, 6.0, arm.n_joints)
    centres = rng.uniform(-0.15, 0.15, (arm.n_joints, 3))
    stiffness = rng.uniform(2e4, 6e4, arm.n_joints) / 9.81   # N m / rad, per kg of g
    truth = with_geometric_errors(arm, rng)
    low, high = arm.joint_limits.T

    def measure(n_poses, seed):
        draw = np.random.default_rng(seed)
        joints = draw.uniform(np.maximum(low, -2.0), np.minimum(high, 2.0),
                              (n_poses, arm.n_joints))
        poses = truth.transform(sagging_joints(arm, joints, masses, centres, stiffness))
        points = poses[:, :3, 3] + poses[:, :3, :3] @ np.array([0.1, 0.0, 0.02])
        tracker = Rotation.from_rotvec([0.1, -0.2, 0.8])
        return joints, tracker.apply(points) + [2.0, -1.0, 0.2] + draw.normal(
            0.0, 2e-5, points.shape)

    return arm, measure


def rms_mm(residual):
    return float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))) * 1e3)


def test_the_compliance_explains_the_sag_that_geometry_cannot(sagging_arm):
    arm, measure = sagging_arm
    joints, points = measure(300, 0)
    fresh_joints, fresh_points = measure(200, 1)
    rigid_geometry = make_method('lm', arm, seed=0, estimate_base=True, estimate_tool=True,
                                 compliance=False).fit(joints, points)
    model = make_method('lm', arm, seed=0, estimate_base=True, estimate_tool=True)
    model.fit(joints, points)
    geometric_only = rms_mm(rigid_geometry.predict(fresh_joints) - fresh_points)
    with_compliance = rms_mm(model.predict(fresh_joints) - fresh_points)
    assert model.stage_cv_['compliance_kept'] and model.compliance_ is not None
    # The sag leaves 0.67 mm to the geometry; with the compliance, what is left is the
    # tracker's noise (0.035 mm RMS distance).
    assert geometric_only > 0.3
    assert with_compliance < 2 * np.sqrt(3) * 2e-5 * 1e3
    # The first joint is vertical: no gravity term can load it.
    assert all(joint != 0 for joint, _, _ in model.compliance_.terms)
    restored = type(model).from_dict(json.loads(json.dumps(model.to_dict())), 'lm', arm)
    assert isinstance(restored.compliance_, JointCompliance)
    np.testing.assert_allclose(restored.predict(fresh_joints), model.predict(fresh_joints),
                               atol=1e-12)


def test_the_compliance_stage_does_no_harm_where_the_arm_does_not_sag(sagging_arm):
    """Geometry alone made the points: the stage is kept only where its CV beat them."""
    arm, _ = sagging_arm
    rng = np.random.default_rng(5)
    truth = with_geometric_errors(arm, rng)
    low, high = arm.joint_limits.T
    joints = rng.uniform(np.maximum(low, -2.0), np.minimum(high, 2.0), (40, arm.n_joints))
    points = truth.position(joints) + rng.normal(0.0, 5e-4, (40, 3))
    fresh = rng.uniform(np.maximum(low, -2.0), np.minimum(high, 2.0), (200, arm.n_joints))
    model = make_method('lm', arm, seed=0).fit(joints, points)
    plain = make_method('lm', arm, seed=0, compliance=False).fit(joints, points)
    # 40 noisy poses: where the gate lets the stage through by chance, it costs little.
    assert rms_mm(model.predict(fresh) - truth.position(fresh)) <= 1.1 * rms_mm(
        plain.predict(fresh) - truth.position(fresh)) + 0.05


@pytest.mark.heavy
def test_the_cli_says_what_the_compliance_stage_did_and_can_leave_it_out(
        sagging_arm, tmp_path, capsys):
    arm, measure = sagging_arm
    joints, points = measure(120, 2)
    data = tmp_path / 'train.csv'
    Dataset(np.arange(len(joints)) * 1e9, joints, points, arm.joint_names,
            arm.joint_types).to_csv(data)
    common = ['calibrate', '--data', str(data), '--robot', str(IRB120), '--seed', '0',
              '--estimate-base', '--estimate-tool']
    assert main([*common, '--out', str(tmp_path / 'with.json'), '--method', 'lm']) == 0
    assert 'joint compliance kept: pose-disjoint CV RMSE' in capsys.readouterr().out
    assert main([*common, '--out', str(tmp_path / 'without.json'), '--method', 'lm-relm',
                 '--no-compliance']) == 0
    capsys.readouterr()
    stored = json.loads((tmp_path / 'without.json').read_text(encoding='utf-8'))
    assert stored['model']['compliance'] is None
    assert main([*common, '--out', str(tmp_path / 'adjoint.json'), '--method',
                 'adjoint-ridge', '--no-compliance']) == 2
    assert 'lm_compliance (--no-compliance) is for lm, lm-relm; adjoint-ridge has no joint ' \
        'compliance stage' in capsys.readouterr().err
