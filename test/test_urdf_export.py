# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
``export-urdf``: the calibrated URDF's forward kinematics are the model's geometry.

The URDF's FK is computed here from the XML alone (origins, axes, scipy's rotations), not by
the project's URDF import, for a DH arm (its URDF written here from the DH table) and for the
IRB120's ROS-Industrial URDF.
"""

from pathlib import Path
from xml.etree import ElementTree

from calib_ros.cli import main
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.extrapolation import faded_position
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import model_document, save_model
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
IRB120_URDF = ROOT.parent / 'shared' / 'data' / 'abb-irb120-faro' / 'irb120_model.urdf'
DH_TABLE = [  # a, alpha, d, theta offset: a 5-joint arm of no robot in the project
    (0.05, np.pi / 2, 0.35, 0.0), (0.40, 0.0, 0.0, np.pi / 2), (0.03, np.pi / 2, 0.0, 0.0),
    (0.0, -np.pi / 2, 0.38, 0.0), (0.0, 0.0, 0.09, 0.3)]


def _origin(xyz, matrix):
    rpy = Rotation.from_matrix(matrix).as_euler('xyz')
    return (f'<origin xyz="{" ".join(repr(float(v)) for v in xyz)}" '
            f'rpy="{" ".join(repr(float(v)) for v in rpy)}"/>')


def dh_urdf():
    """Return a URDF of :data:`DH_TABLE` (each joint about z of its DH frame)."""
    parts = ['<robot name="dh_arm">', '<link name="base"/>']
    previous = np.eye(4)
    parent = 'base'
    for index, (a, alpha, d, offset) in enumerate(DH_TABLE):
        # Standard DH: T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha); the joint turns Rz of frame i-1.
        link = f'link{index + 1}'
        origin = previous
        parts += [f'<link name="{link}"/>',
                  f'<joint name="j{index + 1}" type="revolute">'
                  f'<parent link="{parent}"/><child link="{link}"/>'
                  f'{_origin(origin[:3, 3], origin[:3, :3])}<axis xyz="0 0 1"/>'
                  '<limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>']
        after = np.eye(4)
        after[:3, :3] = (Rotation.from_rotvec([0, 0, offset])
                         * Rotation.from_rotvec([alpha, 0, 0])).as_matrix()
        after[:3, 3] = Rotation.from_rotvec([0, 0, offset]).apply([a, 0, 0]) + [0, 0, d]
        previous, parent = after, link
    parts += ['<link name="flange"/>', '<joint name="flange_joint" type="fixed">'
              f'<parent link="{parent}"/><child link="flange"/>'
              f'{_origin(previous[:3, 3], previous[:3, :3])}</joint>', '</robot>']
    return '\n'.join(parts)


def dh_description(path):
    joints = '\n'.join(
        f'  - {{name: j{i + 1}, type: revolute, a: {a!r}, alpha: {alpha!r}, d: {d!r}, '
        f'theta_offset: {offset!r}, limits: [-2.5, 2.5]}}'
        for i, (a, alpha, d, offset) in enumerate(DH_TABLE))
    path.write_text(f'name: dh_arm\nconvention: standard_dh\njoints:\n{joints}\n'
                    'tool: [0.0, 0.0, 0.0]\n', encoding='utf-8')
    return path


def urdf_fk(text, link, joints):
    """Return the world frames (N, 4, 4) of ``link`` from URDF XML alone."""
    root = ElementTree.fromstring(text)
    by_child = {joint.find('child').get('link'): joint for joint in root.findall('joint')}
    chain = []
    while link in by_child:
        chain.append(by_child[link])
        link = by_child[link].find('parent').get('link')
    frames = np.broadcast_to(np.eye(4), (len(joints), 4, 4)).copy()
    moving = 0
    for joint in reversed(chain):
        origin = joint.find('origin')
        local = np.eye(4)
        local[:3, :3] = Rotation.from_euler(
            'xyz', [float(v) for v in origin.get('rpy').split()]).as_matrix()
        local[:3, 3] = [float(v) for v in origin.get('xyz').split()]
        frames = frames @ local
        if joint.get('type') == 'fixed':
            continue
        axis = np.array([float(v) for v in joint.find('axis').get('xyz').split()])
        motion = np.broadcast_to(np.eye(4), (len(joints), 4, 4)).copy()
        if joint.get('type') == 'prismatic':
            motion[:, :3, 3] = joints[:, moving, None] * axis
        else:
            motion[:, :3, :3] = Rotation.from_rotvec(
                joints[:, moving, None] * axis / np.linalg.norm(axis)).as_matrix()
        frames = frames @ motion
        moving += 1
    return frames


def perturbed_measurements(arm, rng, n_poses=80):
    """Points of ``arm`` with constant errors, a target offset and a tracker frame."""
    low, high = arm.joint_limits.T
    joints = rng.uniform(np.maximum(low, -2.5), np.minimum(high, 2.5), (n_poses, arm.n_joints))
    twists, g_st0 = arm.with_errors(rng.normal(0.0, 2e-3, 6 * (arm.n_joints + 1)))
    poses = arm.transform(joints, twists, g_st0)
    points = poses[:, :3, 3] + poses[:, :3, :3] @ np.array([0.12, 0.01, -0.03])
    rotation = Rotation.from_rotvec([0.2, -0.4, 1.1])
    return joints, rotation.apply(points) + [1.5, -0.7, 0.3] + rng.normal(0, 5e-5, points.shape)


@pytest.mark.parametrize('method', ['lm', 'adjoint-ridge', 'rigid'])
@pytest.mark.parametrize('arm_kind', ['dh', 'urdf'])
def test_the_exported_urdf_gives_the_models_geometry(tmp_path, capsys, arm_kind, method):
    if arm_kind == 'dh':
        urdf = tmp_path / 'dh_arm.urdf'
        urdf.write_text(dh_urdf(), encoding='utf-8')
        robot_path = dh_description(tmp_path / 'dh_arm.yaml')
        robot_args = ['--robot', str(robot_path)]
    else:
        if not IRB120_URDF.exists():
            pytest.skip(f'{IRB120_URDF} absent: ../shared is not checked out')
        urdf, robot_path = IRB120_URDF, IRB120_URDF
        robot_args = ['--robot', str(IRB120_URDF), '--tip-link', 'link_6']
    robot = load_robot(robot_path, tip_link='link_6' if arm_kind == 'urdf' else None)
    joints, points = perturbed_measurements(robot, np.random.default_rng(3))
    model_path = tmp_path / 'model.json'
    assert main(['calibrate', '--data', str(_csv(tmp_path, robot, joints, points)),
                 '--out', str(model_path), '--method', method, '--estimate-base',
                 '--estimate-tool', *robot_args]) == 0
    out = tmp_path / 'calibrated.urdf'
    capsys.readouterr()
    assert main(['export-urdf', '--model', str(model_path), '--urdf', str(urdf), '--out',
                 str(out), *robot_args]) == 0
    printed = capsys.readouterr().out
    assert 'calibration_target' in printed
    text = out.read_text(encoding='utf-8')
    from calib_ros.workflow.model_io import load_model
    model = load_model(model_path, robot)
    fresh = np.random.default_rng(4).uniform(-2.0, 2.0, (50, robot.n_joints))
    tracker = urdf_fk(text, 'calibration_tracker', fresh)
    target = urdf_fk(text, 'calibration_target', fresh)
    in_tracker = np.einsum('nij,nj->ni', np.linalg.inv(tracker), target[:, :, 3])[:, :3]
    # The URDF carries the unloaded geometry: the model's without its joint compliance.
    geometry = model.base_.apply(faded_position(model.nominal_arm_, model.identified_arm_,
                                                fresh, model.joint_range_)) \
        if method != 'rigid' else model.predict_geometric(fresh)
    assert np.max(np.abs(in_tracker - geometry)) < 1e-6
    if getattr(model, 'compliance_', None) is not None:
        assert 'joint compliance under gravity cannot go into a URDF' in printed
    if method == 'adjoint-ridge' and model.regressors_ and any(
            regressor is not None for regressor in model.regressors_):
        assert 'cannot go into a URDF' in printed


def test_a_prismatic_joints_scale_is_a_note_and_the_urdf_holds_the_rest(tmp_path, capsys):
    # The torso's linear sensor reads 0.4 % short: no URDF element scales a joint's reading.
    urdf = ROOT / 'examples' / 'torso_arm' / 'torso_arm.urdf'
    robot = load_robot(urdf)
    rng = np.random.default_rng(5)
    errors = np.concatenate([rng.normal(0.0, 5e-4, 6 * (robot.n_joints + 1)), [4e-3]])
    true_arm = robot.with_geometry(errors)
    low, high = robot.joint_limits.T
    joints = rng.uniform(low, high, (60, robot.n_joints))
    points = true_arm.position(joints) + rng.normal(0.0, 2e-5, (60, 3))
    model_path, out = tmp_path / 'model.json', tmp_path / 'calibrated.urdf'
    assert main(['calibrate', '--data', str(_csv(tmp_path, robot, joints, points)), '--out',
                 str(model_path), '--method', 'lm', '--no-compliance', '--robot',
                 str(urdf)]) == 0
    capsys.readouterr()
    assert main(['export-urdf', '--model', str(model_path), '--urdf', str(urdf), '--out',
                 str(out), '--robot', str(urdf)]) == 0
    printed = capsys.readouterr().out
    from calib_ros.workflow.model_io import load_model
    model = load_model(model_path, robot)
    scale = np.linalg.norm(model.identified_arm_.twists[0, :3])
    assert scale == pytest.approx(1.004, abs=5e-4)
    assert f'torso_lift_joint {scale:.6f} cannot go into a URDF' in printed
    assert any(f'torso_lift_joint {scale:.5f}' in line for line in model.summary_lines())
    fresh = rng.uniform(low, high, (30, robot.n_joints))
    read = fresh.copy()
    read[:, 0] *= scale    # the joint states as the note says
    target = urdf_fk(out.read_text(encoding='utf-8'), 'calibration_target', read)[:, :3, 3]
    assert np.max(np.abs(target - model.predict_geometric(fresh))) < 1e-6


def _csv(tmp_path, robot, joints, points):
    path = tmp_path / 'train.csv'
    Dataset(np.arange(len(joints)) * 1e9, joints, points, robot.joint_names,
            robot.joint_types).to_csv(path)
    return path


def test_a_urdf_of_another_robot_is_refused(tmp_path, capsys):
    urdf = tmp_path / 'dh_arm.urdf'
    urdf.write_text(dh_urdf(), encoding='utf-8')
    robot = load_robot(dh_description(tmp_path / 'dh_arm.yaml'))
    joints, points = perturbed_measurements(robot, np.random.default_rng(5), 30)
    model = tmp_path / 'model.json'
    from calib_ros.methods.registry import make_method
    fitted = make_method('rigid', robot, estimate_base=True, estimate_tool=True).fit(
        joints, points)
    save_model(model_document(fitted, Dataset(np.arange(30) * 1e9, joints, points,
                                              robot.joint_names, robot.joint_types), {}),
               model)
    bent = dh_urdf().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 1 0"/>', 1)
    other = tmp_path / 'other.urdf'
    other.write_text(bent, encoding='utf-8')
    assert main(['export-urdf', '--model', str(model), '--urdf', str(other), '--out',
                 str(tmp_path / 'out.urdf'), '--robot', str(tmp_path / 'dh_arm.yaml')]) == 2
    assert 'is not the nominal arm of the model' in capsys.readouterr().err
    assert not (tmp_path / 'out.urdf').exists()
