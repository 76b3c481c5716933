# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Robot descriptions: POE, standard and modified DH YAML, URDF import, and bad files."""

from pathlib import Path

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import roof_bolter_arm
from calib_ros.kinematics.robot import (
    arm_from_description, description_of, dh_link, load_robot, urdf_to_arm)
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
IRB120_YAML = ROOT / 'examples' / 'abb_irb120' / 'irb120.yaml'
IRB120_URDF = ROOT.parent / 'shared' / 'data' / 'abb-irb120-faro' / 'irb120_model.urdf'


def random_joints(arm, n=200, seed=0):
    low, high = arm.joint_limits.T
    return np.random.default_rng(seed).uniform(low, high, (n, arm.n_joints))


def dh_chain(table, q, modified):
    """Forward kinematics by the plain product of DH link matrices (the reference)."""
    out = []
    for joints in q:
        frame = np.eye(4)
        for (a, alpha, d, offset), value in zip(table, joints):
            frame = frame @ dh_link(a, alpha, d, offset + value, modified)
        out.append(frame[:3, 3])
    return np.array(out)


@pytest.mark.parametrize('modified', [False, True])
def test_dh_descriptions_match_the_link_matrix_product(modified):
    table = np.array([[0.0, -np.pi / 2, 0.29, 0.0], [0.27, 0.0, 0.0, -np.pi / 2],
                      [0.07, -np.pi / 2, 0.0, 0.0], [0.0, np.pi / 2, 0.302, 0.0]])
    document = {'name': 'four', 'convention': 'modified_dh' if modified else 'standard_dh',
                'tool': [0.0, 0.0, 0.0],
                'joints': [{'name': f'j{i}', 'type': 'revolute', 'a': float(a),
                            'alpha': float(alpha), 'd': float(d), 'theta_offset': float(off),
                            'limits': [-3.0, 3.0]} for i, (a, alpha, d, off) in enumerate(table)]}
    arm = arm_from_description(document)
    q = random_joints(arm)
    assert np.max(np.abs(arm.position(q) - dh_chain(table, q, modified))) < 1e-12


def test_prismatic_dh_joint_slides_along_z():
    document = {'name': 'slide', 'convention': 'standard_dh', 'tool': [0.1, 0.0, 0.0],
                'joints': [{'name': 'lift', 'type': 'prismatic', 'a': 0.0, 'alpha': 0.0,
                            'd': 0.5, 'theta_offset': 0.0, 'limits': [0.0, 1.0]}]}
    arm = arm_from_description(document)
    assert np.allclose(arm.position([[0.25]]), [[0.1, 0.0, 0.75]])


def test_irb120_yaml_matches_its_urdf_to_1e_9():
    if not IRB120_URDF.exists():
        pytest.skip(f'{IRB120_URDF} absent (../shared is not checked out)')
    dh = load_robot(IRB120_YAML)
    urdf = urdf_to_arm(IRB120_URDF, base_link='base_link', tip_link='link_6')
    assert urdf.joint_names == dh.joint_names
    assert np.allclose(urdf.joint_limits, dh.joint_limits, atol=1e-5)
    q = random_joints(dh)
    assert np.max(np.abs(urdf.position(q) - dh.position(q))) < 1e-9


def test_urdf_with_two_leaves_needs_a_tip_link():
    if not IRB120_URDF.exists():
        pytest.skip(f'{IRB120_URDF} absent (../shared is not checked out)')
    with pytest.raises(ConfigError, match='name base_link and tip_link'):
        load_robot(IRB120_URDF)


def test_roof_bolter_as_a_poe_description_gives_the_appendix_a_poses(tmp_path):
    path = tmp_path / 'roof_bolter.yaml'
    path.write_text(yaml.safe_dump(description_of(roof_bolter_arm())), encoding='utf-8')
    arm = load_robot(path)
    kinematics = RoofBolterKinematics()
    q = random_joints(arm, seed=3)
    assert np.max(np.abs(arm.transform(q) - kinematics.transform(q))) < 1e-9
    assert arm.joint_types == kinematics.joint_types


@pytest.mark.parametrize('change, message', [
    ({'convention': 'euler'}, 'convention: expected one of'),
    ({'joints': []}, 'joints: expected a non-empty list'),
    ({'g_st0': [[1, 0], [0, 1]]}, 'g_st0: expected a 4x4 matrix'),
    ({'tool': [0, 0, 0]}, "takes 'g_st0', not 'tool'"),
    ({'colour': 'orange'}, r"unknown keys \['colour'\]"),
])
def test_bad_descriptions_are_refused_with_the_key(change, message):
    document = description_of(roof_bolter_arm())
    document.update(change)
    with pytest.raises(ConfigError, match=message):
        arm_from_description(document)


@pytest.mark.parametrize('joint_change, message', [
    ({'type': 'helical'}, r'joints\[0\].type: expected one of'),
    ({'limits': [1.0, -1.0]}, r'joints\[0\].limits: expected \[lower, upper\]'),
    ({'twist': [0, 0, 0, 0, 0, 2]}, 'needs a unit axis'),
    ({'twist': [0, 0, 'x', 0, 0, 1]}, r'joints\[0\].twist: expected a list of 6'),
])
def test_bad_joints_are_refused_with_their_index(joint_change, message):
    document = description_of(roof_bolter_arm())
    document['joints'][0].update(joint_change)
    with pytest.raises(ConfigError, match=message):
        arm_from_description(document)


def test_a_prismatic_joints_twist_in_a_description_is_a_unit_direction():
    # A scale other than 1 is what a calibration identifies, not what a description gives.
    document = description_of(roof_bolter_arm())
    extension = document['joints'][2]
    assert extension['type'] == 'prismatic'
    extension['twist'] = [2.0 * value for value in extension['twist']]
    with pytest.raises(ConfigError, match=r'joints\[2\].twist: a prismatic joint needs a unit '
                                          r'direction v, got \|v\| = 2'):
        arm_from_description(document)


def test_missing_or_unreadable_robot_files_name_the_path(tmp_path):
    with pytest.raises(ConfigError, match='neither a built-in robot'):
        load_robot(tmp_path / 'nowhere.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed', encoding='utf-8')
    with pytest.raises(ConfigError, match='cannot read the robot description'):
        load_robot(bad)
    python = tmp_path / 'evil.yaml'
    python.write_text('!!python/object/apply:os.system ["true"]', encoding='utf-8')
    with pytest.raises(ConfigError, match='cannot read the robot description'):
        load_robot(python)
