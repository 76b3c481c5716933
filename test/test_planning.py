# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Pose planning (D-optimal) and target pre-compensation through the CLI."""

from calib_ros.cli import main
from calib_ros.kinematics.poe import iiwa7_arm
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import read_joint_columns
from calib_ros.workflow.planning import plan_poses
import numpy as np


def test_planned_poses_determine_the_parameters_better_than_random_ones():
    ranges = np.asarray(TwinConfig().workspace)
    plan = plan_poses(RoofBolterKinematics(), 40, ranges, n_candidates=1500, seed=2)
    assert plan['joints'].shape == (40, 6)
    assert np.all((plan['joints'] >= ranges[:, 0]) & (plan['joints'] <= ranges[:, 1]))
    assert plan['planned']['log_det'] > plan['random']['log_det']
    assert plan['planned']['mean_std_per_noise'] < 0.8 * plan['random']['mean_std_per_noise']
    # The structurally unidentifiable parameters are left out of the design.
    assert 'f' not in plan['names'] or 'h' not in plan['names']


def test_planning_works_for_any_serial_arm():
    arm = iiwa7_arm()
    plan = plan_poses(arm, 20, arm.joint_limits * 0.9, n_candidates=500)
    assert plan['joints'].shape == (20, 7)
    assert plan['planned']['condition_number'] < plan['random']['condition_number']


def test_plan_poses_and_compensate_commands(tmp_path, capsys):
    out = tmp_path / 'poses.csv'
    assert main(['plan-poses', '--n', '12', '--candidates', '400', '--out', str(out)]) == 0
    assert 'D-optimal (planned)' in capsys.readouterr().out
    # joint_state_node reads plan files so: the joint names as the header, no stamps.
    _, poses = read_joint_columns(out, stamped=False)
    assert poses.shape == (12, 6)
    assert main(['simulate', '--out', str(tmp_path), '--split', 'pose']) == 0
    model = tmp_path / 'model.json'
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model),
                 '--method', 'lm-relm', '--seed', '0']) == 0
    capsys.readouterr()
    targets = tmp_path / 'targets.csv'
    targets.write_text('x,y,z\n3.5,0.2,1.8\n3.6,0.3,1.9\n', encoding='utf-8')
    commands = tmp_path / 'commands.csv'
    assert main(['compensate', '--model', str(model), '--targets', str(targets), '--out',
                 str(commands)]) == 0
    assert 'model error at the targets at most 0.0' in capsys.readouterr().out
    _, joints = read_joint_columns(commands, stamped=False)
    assert joints.shape == (2, 6)
    assert main(['compensate', '--model', str(model), '--target', '3.5,0.2']) == 2
    assert '--target: expected x,y,z' in capsys.readouterr().err
