# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
No fit dies: every method on random arms and small, degenerate pose sets.

The arms are drawn here: standard DH, modified DH and URDF chains of 4 to 8 joints, a
quarter of them prismatic, with random link geometry. The training sets hold 8 to 60 poses,
drawn over the limits, or degenerate: a joint that never moves, one within 2.5 % of its
range, poses clustered about a few configurations, a single joint moving, each pose visited
four times. The points carry random geometric errors (the prismatic joints' scales among
them), noise from none to 1 mm, a target offset, and sit in a random tracker frame (or in
the base frame, as ``--estimate-base`` off says, most of the time). Whatever comes, a fit
returns a model that trains no worse than the rigid fit, or raises a CalibRosError that says
why: never another exception.
"""

from collections import Counter

from calib_ros.errors import CalibRosError
from calib_ros.kinematics.robot import arm_from_description, urdf_string_to_arm
from calib_ros.methods.registry import applicable_methods, make_method
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_serial_lm import random_poses as serial_arm_poses

#: The drawn arm's conventions and the pose sets' kinds. Each case is one (method, kind,
#: convention) triple, each triple once: CASES of them, in that order of the digits, so that
#: every method meets every kind of pose set on every convention (drawn at random, even 320
#: cases leave about one triple in twenty out). Everything else about a case (the
#: number of joints, which are prismatic, the geometry, the poses' count, the errors, the
#: noise, the frames) is drawn from its seed.
CONVENTIONS = ('standard_dh', 'modified_dh', 'urdf')
DEGENERATE = ('none', 'frozen', 'narrow', 'clustered', 'one_joint', 'repeated')
METHODS = ('rigid', 'lm', 'lm-relm', 'adjoint-ridge', 'adjoint-lasso', 'adjoint-elasticnet',
           'auto')
CASES = len(METHODS) * len(DEGENERATE) * len(CONVENTIONS)
#: Tests of CASES / CHUNKS cases each: short, so that the two workers of ./scripts/test end
#: together rather than one waiting on the other's last long chunk; and six cases, so that
#: one refusal in a chunk passes its check that most cases give a model.
CHUNKS = 21
#: auto's candidates here: each method is drawn on its own in the other cases, so auto is
#: tested for what is its own (folds, the race, a failing candidate ranked out) on a few
#: of them, at a fraction of the cost of all nine (with LASSO on 2 inner folds, below).
AUTO_CANDIDATES = ('rigid', 'lm', 'adjoint-ridge')


def random_arm(rng, convention=None):
    """Return a random 4-8 joint arm of a ``CONVENTIONS`` convention (None: drawn)."""
    n_joints = int(rng.integers(4, 9))
    kinds = ['prismatic' if rng.random() < 0.25 else 'revolute' for _ in range(n_joints)]
    if convention is None:
        convention = str(rng.choice(CONVENTIONS))
    if convention != 'urdf':
        joints = [{'name': f'j{index + 1}', 'type': kind, 'a': float(rng.uniform(-0.4, 0.4)),
                   'alpha': float(rng.choice([0.0, np.pi / 2, -np.pi / 2]) + rng.normal(0, 0.05)),
                   'd': float(rng.uniform(-0.3, 0.4)),
                   'theta_offset': float(rng.uniform(-np.pi, np.pi)),
                   'limits': [-0.3, 0.3] if kind == 'prismatic' else [-2.5, 2.5]}
                  for index, kind in enumerate(kinds)]
        return arm_from_description({'name': 'random', 'convention': convention, 'joints': joints,
                                     'tool': [0.0, 0.0, 0.0]})
    links = ''.join(f'<link name="l{index}"/>' for index in range(n_joints + 2))
    chain = []
    for index, kind in enumerate(kinds):
        xyz = ' '.join(f'{value:.4f}' for value in rng.uniform(-0.3, 0.3, 3))
        rpy = ' '.join(f'{value:.4f}' for value in rng.choice([0.0, np.pi / 2, -np.pi / 2], 3))
        axis = ' '.join(str(value) for value in np.eye(3, dtype=int)[int(rng.integers(3))])
        limit = 0.3 if kind == 'prismatic' else 2.5
        chain.append(f'<joint name="j{index + 1}" type="{kind}"><parent link="l{index}"/>'
                     f'<child link="l{index + 1}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
                     f'<axis xyz="{axis}"/><limit lower="{-limit}" upper="{limit}" '
                     'effort="1" velocity="1"/></joint>')
    chain.append(f'<joint name="tip" type="fixed"><parent link="l{n_joints}"/>'
                 f'<child link="l{n_joints + 1}"/><origin xyz="0.1 0 0.05" rpy="0 0 0"/>'
                 '</joint>')
    return urdf_string_to_arm(f'<robot name="random_urdf">{links}{"".join(chain)}</robot>')


def random_poses(rng, arm, n_poses, kind):
    """Return ``n_poses`` joint readings within the limits, degenerate as ``kind`` says."""
    if kind in ('none', 'frozen', 'narrow'):
        return serial_arm_poses(rng, arm, n_poses, kind)
    low, high = arm.joint_limits.T
    joints = rng.uniform(low, high, size=(n_poses, arm.n_joints))
    one = int(rng.integers(arm.n_joints))
    if kind == 'clustered':
        centres = rng.uniform(low, high, size=(int(rng.integers(2, 5)), arm.n_joints))
        joints = np.clip(centres[rng.integers(len(centres), size=n_poses)]
                         + rng.normal(0, 0.03, joints.shape) * (high - low), low, high)
    elif kind == 'one_joint':
        joints[:] = rng.uniform(low, high)
        joints[:, one] = rng.uniform(low[one], high[one], n_poses)
    elif kind == 'repeated':
        distinct = joints[:max(3, n_poses // 4)]
        joints = np.repeat(distinct, 4, axis=0)[:n_poses]
        joints = joints + rng.normal(0, 1e-4, joints.shape)
    return joints


def measure(rng, arm, joints, in_tracker_frame):
    """Return the points of a perturbed ``arm`` with a target offset, noise and a frame."""
    errors = rng.normal(0.0, float(rng.choice([1e-4, 3e-3])),
                        6 * (arm.n_joints + 1) + len(arm.prismatic_joints))
    poses = arm.with_geometry(errors).transform(joints)
    tool = rng.uniform(-0.3, 0.3, 3) * rng.random()
    points = poses[:, :3, 3] + poses[:, :3, :3] @ tool
    if in_tracker_frame:
        points = Rotation.random(random_state=rng).apply(points) + rng.uniform(-3, 3, 3)
    return points + rng.normal(0.0, float(rng.choice([0.0, 1e-5, 1e-4, 1e-3])), points.shape)


def rms(residual):
    return float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))


def fit_case(case):
    """Fit one drawn case; return (method, what happened: 'model' or the error's message)."""
    method_index, rest = divmod(case, len(DEGENERATE) * len(CONVENTIONS))
    kind_index, convention_index = divmod(rest, len(CONVENTIONS))
    method, kind = METHODS[method_index], DEGENERATE[kind_index]
    rng = np.random.default_rng(case)
    arm = random_arm(rng, CONVENTIONS[convention_index])
    n_poses = int(rng.integers(8, 61))
    joints = random_poses(rng, arm, n_poses, kind)
    estimate_base, estimate_tool = bool(rng.random() < 0.6), bool(rng.random() < 0.6)
    measured = measure(rng, arm, joints, estimate_base or rng.random() < 0.2)
    assert method in applicable_methods(arm), f'case {case}: {method} not for {arm.name}'
    settings = {}
    if method == 'auto':
        lasso = ('adjoint-lasso:cv_folds=2', make_method('adjoint-lasso', arm, cv_folds=2))
        settings = {'cv_folds': 3, 'candidates': (*AUTO_CANDIDATES, lasso)}
    where = (f'case {case}: {method} on a {arm.n_joints}-joint {arm.name} arm, {n_poses} '
             f'poses ({kind}), estimate_base {estimate_base}, estimate_tool {estimate_tool}')
    try:
        model = make_method(method, arm, seed=case, estimate_base=estimate_base,
                            estimate_tool=estimate_tool, **settings).fit(joints, measured)
    except CalibRosError as err:
        assert str(err), where
        return method, str(err)
    rigid = make_method('rigid', arm, estimate_base=estimate_base,
                        estimate_tool=estimate_tool).fit(joints, measured)
    predicted = model.predict(joints)
    assert np.all(np.isfinite(predicted)), where
    trained, bar = rms(predicted - measured), rms(rigid.predict(joints) - measured)
    assert trained <= bar * (1 + 1e-6) + 1e-9, f'{where}: {trained} m > the rigid fit {bar} m'
    return method, 'model'


def _message_kind(text) -> str:
    """Return an error message with its numbers taken out, to count messages by kind."""
    return ''.join('#' if character.isdigit() else character for character in text)[:90]


@pytest.mark.parametrize('chunk', range(CHUNKS))
def test_no_fit_raises_anything_but_a_clear_calib_ros_error(chunk):
    outcomes = [fit_case(case) for case in range(chunk, CASES, CHUNKS)]
    # Most cases must give a model: a method that refused everything would pass otherwise.
    assert sum(what == 'model' for _, what in outcomes) >= 0.8 * len(outcomes), Counter(
        (method, _message_kind(what)) for method, what in outcomes if what != 'model')
