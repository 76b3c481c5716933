# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
An independent baseline: a plain least-squares fit of an arm's identifiable geometry.

Written with numpy and scipy alone, from the arm's own description (a URDF file, or the roof
bolter's Appendix-A matrices as the paper prints them), so that it shares no code with
calib_ros and keeps its figures honest. The parameters are the base-from-tracker transform,
the target point on the last link, every joint's zero offset and every joint origin's
translation and rotation errors (the roof bolter: its eleven Appendix-A lengths, its six
joint-sensor offsets and the extension sensor's scale). The identifiable ones are chosen on
the training poses' own column-scaled Jacobian by QR with column pivoting, the standard
practice, and fitted unregularized by Levenberg-Marquardt: no prior, no residual model.
"""

import xml.etree.ElementTree as ElementTree

import numpy as np
from scipy.linalg import qr
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

#: |R_kk| / |R_00| of the pivoted QR below which a parameter counts as unidentifiable.
QR_TOLERANCE = 1e-6
#: Finite-difference step of the Jacobian (rad or m).
STEP = 1e-7


def _rotation(rpy):
    return Rotation.from_euler('xyz', rpy).as_matrix()


def _axis_rotation(axis, angle):
    """Return rotations (N, 3, 3) by ``angle`` (N,) about the unit ``axis`` (3,)."""
    return Rotation.from_rotvec(np.outer(angle, axis)).as_matrix()


class UrdfChain:
    """
    The kinematic chain of a URDF from its root to its last link, with error parameters.

    ``position(theta, joints)`` gives the last link's point ``theta``'s target in the
    tracker's frame. ``theta`` is: the base (rotation vector, translation: 6), the target
    point in the last link (3), then per movable joint its zero offset (1), its origin's
    translation error (3) and rotation error (3, roll-pitch-yaw added to the origin's).
    """

    def __init__(self, path):
        with open(path, encoding='utf-8') as stream:
            # Exported URDFs often start with blank lines before the XML declaration.
            root = ElementTree.fromstring(stream.read().lstrip())
        joints = {joint.find('child').get('link'): joint for joint in root.iter('joint')}
        children = {joint.find('parent').get('link') for joint in root.iter('joint')}
        chain = []
        for leaf in (link.get('name') for link in root.iter('link')
                     if link.get('name') not in children):
            path, link = [], leaf
            while link in joints:
                path.append(joints[link])
                link = joints[link].find('parent').get('link')
            chain = max(chain, path, key=len)   # the longest: the arm, not a side frame
        self.links = []
        for joint in reversed(chain):
            origin = joint.find('origin')
            xyz = np.array([float(v) for v in origin.get('xyz', '0 0 0').split()])
            rpy = np.array([float(v) for v in origin.get('rpy', '0 0 0').split()])
            axis_element = joint.find('axis')
            axis_text = '1 0 0' if axis_element is None else axis_element.get('xyz')
            axis = np.array([float(v) for v in axis_text.split()])
            self.links.append((joint.get('type'), xyz, rpy, axis / np.linalg.norm(axis)))
        self.movable = [link for link in self.links if link[0] != 'fixed']
        self.n_joints = len(self.movable)
        self.n_parameters = 9 + 7 * self.n_joints

    def names(self) -> list:
        """Return the parameters' names, in ``theta``'s order."""
        names = ['base_rx', 'base_ry', 'base_rz', 'base_x', 'base_y', 'base_z',
                 'target_x', 'target_y', 'target_z']
        for index in range(self.n_joints):
            names += [f'j{index + 1}_{part}' for part in
                      ('zero', 'x', 'y', 'z', 'roll', 'pitch', 'yaw')]
        return names

    def position(self, theta, joints) -> np.ndarray:
        """Return the target (N, 3) in the tracker's frame."""
        joints = np.atleast_2d(joints)
        rotation = np.broadcast_to(np.eye(3), (len(joints), 3, 3))
        origin = np.zeros((len(joints), 3))
        movable = 0
        for kind, xyz, rpy, axis in self.links:
            if kind == 'fixed':
                offset, turn, errors = xyz, _rotation(rpy), None
            else:
                errors = theta[9 + 7 * movable:16 + 7 * movable]
                offset, turn = xyz + errors[1:4], _rotation(rpy + errors[4:7])
            origin = origin + rotation @ offset
            rotation = rotation @ turn
            if kind == 'prismatic':
                origin = origin + (rotation @ axis) * (joints[:, movable] + errors[0])[:, None]
            elif kind != 'fixed':
                rotation = rotation @ _axis_rotation(axis, joints[:, movable] + errors[0])
            if kind != 'fixed':
                movable += 1
        point = origin + rotation @ theta[6:9]
        return point @ Rotation.from_rotvec(theta[:3]).as_matrix().T + theta[3:6]


def _rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((len(angle), 4, 4))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = out[:, 3, 3] = 1.0
    return out


class AppendixA:
    """
    The roof bolter of the ELGA-RELM paper, Appendix A, with sensor errors.

    ``theta``: a, b, c, d, e, f, g, h, x6, y6, z6 (m), the six joint-sensor offsets (rad, m)
    and the extension sensor's scale error, so that the actual joints are the readings plus
    the offsets and the extension ``(1 + scale) d3``. Positions in the base frame.
    """

    DESIGN = np.array([0.230, 0.139, 2.180, 0.0, 0.220, -0.191, 0.643, -0.220,
                       -1.385, -0.131, 0.435])
    n_parameters = 18

    def names(self) -> list:
        """Return the parameters' names, in ``theta``'s order."""
        return ['a', 'b', 'c', 'd', 'e', 'f', 'g', 'h', 'x6', 'y6', 'z6',
                *(f'offset_{i + 1}' for i in range(6)), 'scale_3']

    def start(self) -> np.ndarray:
        """Return the design parameters and no sensor error."""
        return np.concatenate([self.DESIGN, np.zeros(7)])

    def position(self, theta, joints) -> np.ndarray:
        """Return the mast end (N, 3) as the paper's product T_1^B ... T_T^6."""
        q = np.atleast_2d(joints) + theta[11:17]
        q[:, 2] = q[:, 2] + theta[17] * np.atleast_2d(joints)[:, 2]
        a, b, c, d, e, f, g, h, x6, y6, z6 = theta[:11]
        n = len(q)

        def fixed(rows, translation):
            matrix = np.zeros((n, 4, 4))
            matrix[:, :3, :3] = rows
            matrix[:, :3, 3] = translation
            matrix[:, 3, 3] = 1.0
            return matrix

        t1 = _rot_z(q[:, 0])
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        t2 = np.zeros((n, 4, 4))
        t2[:, 0, 0], t2[:, 0, 1], t2[:, 0, 3] = c2, -s2, a
        t2[:, 1, 2] = 1.0
        t2[:, 2, 0], t2[:, 2, 1], t2[:, 2, 3] = -s2, -c2, b
        t2[:, 3, 3] = 1.0
        t3 = fixed(np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]), 0.0)
        t3[:, 0, 3], t3[:, 1, 3] = q[:, 2] + c, d
        c4, s4 = np.cos(q[:, 3]), np.sin(q[:, 3])
        t4 = np.zeros((n, 4, 4))
        t4[:, 0, 2] = -1.0
        t4[:, 1, 0], t4[:, 1, 1] = s4, c4
        t4[:, 2, 0], t4[:, 2, 1] = c4, -s4
        t4[:, 3, 3] = 1.0
        c5, s5 = np.cos(q[:, 4]), np.sin(q[:, 4])
        t5 = np.zeros((n, 4, 4))
        t5[:, 0, 0], t5[:, 0, 1], t5[:, 0, 3] = c5, -s5, e
        t5[:, 1, 2], t5[:, 1, 3] = -1.0, f
        t5[:, 2, 0], t5[:, 2, 1] = s5, c5
        t5[:, 3, 3] = 1.0
        c6, s6 = np.cos(q[:, 5]), np.sin(q[:, 5])
        t6 = np.zeros((n, 4, 4))
        t6[:, 0, 2], t6[:, 0, 3] = 1.0, g
        t6[:, 1, 0], t6[:, 1, 1] = s6, c6
        t6[:, 2, 0], t6[:, 2, 1], t6[:, 2, 3] = -c6, s6, h
        t6[:, 3, 3] = 1.0
        tool = fixed(np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]]), [x6, y6, z6])
        product = t1 @ t2 @ t3 @ t4 @ t5 @ t6 @ tool
        return product[:, :3, 3]


def kabsch(source, target):
    """Return (R, t) with ``target ~ source @ R.T + t`` (the rigid fit by SVD)."""
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((source - source_mean).T @ (target - target_mean))
    flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    rotation = vt.T @ flip @ u.T
    return rotation, target_mean - source_mean @ rotation.T


def _jacobian(model, theta, joints) -> np.ndarray:
    columns = []
    for index in range(len(theta)):
        step = np.zeros(len(theta))
        step[index] = STEP
        columns.append(((model.position(theta + step, joints)
                         - model.position(theta - step, joints)) / (2 * STEP)).reshape(-1))
    return np.stack(columns, axis=1)


def identifiable(model, theta, joints, candidates) -> np.ndarray:
    """Return the indices of ``candidates`` that the poses identify (pivoted QR)."""
    jacobian = _jacobian(model, theta, joints)[:, candidates]
    norms = np.linalg.norm(jacobian, axis=0)
    seen = norms > 0
    scaled = jacobian[:, seen] / norms[seen]
    _, r, pivots = qr(scaled, mode='economic', pivoting=True)
    diagonal = np.abs(np.diag(r))
    rank = int(np.sum(diagonal > QR_TOLERANCE * diagonal[0]))
    return np.sort(np.asarray(candidates)[np.flatnonzero(seen)[pivots[:rank]]])


class PlainFit:
    """
    Fit ``model``'s identifiable parameters by plain least squares; predict with them.

    ``rigid`` fits the base and the target point alone (URDF arms); otherwise every
    identifiable parameter, or of ``only`` (names of ``model.names()``) alone, the others at
    their start. ``place_base``: the points are in a tracker's frame.
    """

    def __init__(self, model, rigid=False, place_base=True, only=None):
        self.model, self.rigid, self.place_base = model, rigid, place_base
        self.only = only

    def fit(self, joints, measured) -> 'PlainFit':
        """Fit on readings (N, n) and points (N, 3) m; return ``self``."""
        model = self.model
        if isinstance(model, AppendixA):
            theta = model.start()
            candidates = np.arange(model.n_parameters)
        else:
            theta = np.zeros(model.n_parameters)
            # The base's start: the rigid fit of the nominal flange points.
            rotation, translation = kabsch(model.position(theta, joints), measured)
            theta[:3] = Rotation.from_matrix(rotation).as_rotvec()
            theta[3:6] = translation
            candidates = np.arange(9 if self.rigid else model.n_parameters)
            if not self.place_base:
                theta[:6] = 0.0
                candidates = candidates[candidates >= 6]
        if self.only is not None:
            names = model.names()
            candidates = np.array([index for index in candidates if names[index] in self.only])
        self.free_ = identifiable(model, theta, joints, candidates)

        def residuals(x):
            full = theta.copy()
            full[self.free_] = x
            return (model.position(full, joints) - measured).reshape(-1)

        solution = least_squares(residuals, theta[self.free_], method='lm', x_scale='jac')
        self.theta_ = theta.copy()
        self.theta_[self.free_] = solution.x
        return self

    def predict(self, joints) -> np.ndarray:
        """Return the fitted arm's points (N, 3)."""
        return self.model.position(self.theta_, joints)
