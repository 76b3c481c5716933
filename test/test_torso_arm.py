# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""An 8-joint arm (a prismatic torso lift and 7 revolute joints) from a URDF, on 37 poses."""

from pathlib import Path

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
import numpy as np
import pytest

URDF = Path(__file__).resolve().parents[1] / 'examples' / 'torso_arm' / 'torso_arm.urdf'
#: The twin of bench/bench_small_data.py: mm and mrad of geometric error, 0.1 mm noise.
TWIN = {'error_translation': 1e-3, 'error_rotation': 2e-3, 'tracker_noise': 1e-4,
        'tracker_rotation': (0.01, -0.02, 0.5), 'tracker_translation': (1.5, -0.3, 0.2),
        'tool_offset': (0.02, 0.01, -0.01)}


@pytest.fixture(scope='module')
def campaign():
    arm = load_robot(URDF)
    twin = ArmTwin(ArmTwinConfig.for_arm(arm, seed=0, **TWIN))
    rng = np.random.default_rng(100)
    train, test = twin.plan_poses(37, rng), twin.plan_poses(600, rng)
    floor = np.sqrt(3) * twin.config.tracker_noise
    return arm, train, twin.measure(train, rng), test, twin.measure(test, rng), floor


def test_the_urdf_is_a_prismatic_torso_and_seven_revolute_joints():
    arm = load_robot(URDF)
    assert arm.joint_types == ('prismatic',) + ('revolute',) * 7


@pytest.mark.parametrize('method', ['lm', 'lm-relm',
                                    pytest.param('auto', marks=pytest.mark.heavy)])
def test_every_least_squares_method_comes_within_1_3x_of_the_noise_floor(campaign, method):
    arm, train, measured, test, truth, floor = campaign
    model = make_method(method, arm, seed=0, estimate_base=True, estimate_tool=True)
    model.fit(train, measured)
    held_out = np.sqrt(np.mean(np.sum((model.predict(test) - truth) ** 2, axis=1)))
    assert held_out < 1.3 * floor
