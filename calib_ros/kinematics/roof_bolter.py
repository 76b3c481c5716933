# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Forward kinematics of the roof bolter's boom-and-mast arm (Appendix A of the ELGA-RELM paper).

The chain is ``T_T^B = T_1^B T_2^1 T_3^2 T_4^3 T_5^4 T_6^5 T_T^6``. Every link has the form
``Trans(t) @ R_fixed @ Rz(theta)`` (revolute) or ``Trans(t + d * axis) @ R_fixed`` (the prismatic
boom extension), and every translation ``t`` is linear in the eleven geometric parameters
``a..h, x6, y6, z6``. The mast-end position is therefore *exactly* affine in the parameters,

    p(q; params) = A(q) @ params + b(q),

which the identification uses: :meth:`RoofBolterKinematics.position_model` returns ``A`` and ``b``,
so evaluating thousands of candidate parameter vectors is a matrix product.

Units are SI throughout: metres and radians.
"""

import math

from calib_ros.errors import ShapeError
from calib_ros.kinematics.roof_bolter_chain import (
    LINKS, one_pose, PARAMETER_AXES, PARAMETER_LINKS, PARAMETER_NAMES, position_of_one,
    SLIDING_LINKS, translation_matrix, TURN_JOINTS, TURN_TERMS, TURNING_LINKS)
from calib_ros.kinematics.transforms import check_joints, rot_z
import numpy as np

JOINT_NAMES = (
    'boom_swing', 'boom_lift', 'boom_extension', 'mast_pitch', 'mast_swing', 'mast_roll',
)
JOINT_TYPES = ('revolute', 'revolute', 'prismatic', 'revolute', 'revolute', 'revolute')

#: Design values of the eleven geometric parameters, metres (paper, section 3.1).
DESIGN_PARAMETERS = np.array(
    [0.230, 0.139, 2.180, 0.0, 0.220, -0.191, 0.643, -0.220, -1.385, -0.131, 0.435])

#: Joint limits of the default machine, (lower, upper) in rad or m, in :data:`JOINT_NAMES` order.
JOINT_LIMITS = np.array([
    [-0.60, 0.60],
    [-0.60, 0.30],
    [0.00, 1.00],
    [-0.80, 0.80],
    [-0.80, 0.80],
    [-0.40, 0.40],
])

_I3 = np.eye(3)
#: Up to this many poses, :meth:`RoofBolterKinematics.frames` keeps its last answer.
POSE_CACHE_ROWS = 64


def check_parameters(params, n_params: int = len(PARAMETER_NAMES)) -> np.ndarray:
    """Return ``params`` as a float array of shape (n_params,) or (M, n_params)."""
    array = np.asarray(params, dtype=float)
    if array.ndim not in (1, 2) or array.shape[-1] != n_params:
        raise ShapeError(
            f'params: expected shape ({n_params},) or (M, {n_params}), got {np.shape(params)}')
    return array


class _PoseEntry:
    """What the kinematics kept of the last few poses: frames and position model, if made."""

    __slots__ = ('key', 'frames', 'model', 'one')

    def __init__(self, key):
        self.key, self.frames, self.model, self.one = key, None, None, None


def _read_only(*arrays):
    for array in arrays:
        array.flags.writeable = False


class Frames:
    """
    Per-link frames of the chain for N poses, before the parameters are applied.

    Made of ``chain`` (8, N, 3, 3), the base-frame rotations of the base and after each link:
    ``parent_rotations[k]`` (N, 3, 3) is that of the frame link ``k``'s translation is
    expressed in, ``rotations[k]`` the one after link ``k`` (both views of ``chain``).
    Rotations do not depend on the geometric parameters.
    """

    __slots__ = ('parent_rotations', 'rotations')

    def __init__(self, chain):
        self.parent_rotations, self.rotations = chain[:-1], chain[1:]


class RoofBolterKinematics:
    """
    Appendix-A kinematics of the roof bolter, vectorized over poses and parameter vectors.

    Parameters
    ----------
    design_parameters : array_like, shape (11,), optional
        The parameters used when a method is called without ``params``; defaults to
        :data:`DESIGN_PARAMETERS`.
    joint_limits : array_like, shape (6, 2), optional
        The machine's joint limits (rad, m); defaults to :data:`JOINT_LIMITS`.
    joint_names : sequence of 6 str, optional
        The machine's own names of the joints, in the chain's order; :data:`JOINT_NAMES`.
    name : str
        The robot's name, which model files and sample stores record.

    """

    joint_types = JOINT_TYPES
    parameter_names = PARAMETER_NAMES

    def __init__(self, design_parameters=None, joint_limits=None, joint_names=JOINT_NAMES,
                 name='roof_bolter'):
        if design_parameters is None:
            design_parameters = DESIGN_PARAMETERS
        self.design_parameters = check_parameters(design_parameters).copy()
        if self.design_parameters.ndim != 1:
            raise ShapeError('design_parameters: expected shape (11,)')
        self.joint_limits = np.array(JOINT_LIMITS if joint_limits is None else joint_limits,
                                     dtype=float)
        self.joint_names = tuple(joint_names)
        self.name = str(name)
        self._pose_cache = None
        if self.joint_limits.shape != (len(JOINT_NAMES), 2) or \
                len(self.joint_names) != len(JOINT_NAMES):
            raise ShapeError(f'{self.name}: expected {len(JOINT_NAMES)} joint names and limits '
                             f'(6, 2), got {len(self.joint_names)} and {self.joint_limits.shape}')
        n_params = len(PARAMETER_NAMES)
        self._selectors = tuple(translation_matrix(link, n_params) for link in LINKS)

    @property
    def n_joints(self) -> int:
        """Return the number of joints (6)."""
        return len(JOINT_NAMES)

    def frames(self, joints) -> Frames:
        """
        Compose the joint-dependent rotations of every link for (N, 6) joint readings.

        The frames (and :meth:`position_model`) of the last few poses asked for are kept,
        read-only: a corrected pose asks for them three times (orientation, nominal and
        calibrated position), and on arrays of one pose composing them costs more than all
        the rest of the pose.
        """
        q = check_joints(joints, len(JOINT_NAMES))
        entry = self._small_pose_entry(q)
        if entry is None:
            return Frames(self._compose_chain(q))
        if entry.frames is None:
            chain = self._compose_chain(q)
            chain.flags.writeable = False   # and so the views of it that Frames hands out
            entry.frames = Frames(chain)
        return entry.frames

    @staticmethod
    def _compose_chain(q) -> np.ndarray:
        # Every turning link's R_fixed @ Rz(theta) at once, from the premultiplied terms of
        # Rz: on one pose, half the time of composing them link by link.
        fixed, cos_term, sin_term = TURN_TERMS
        theta = q[:, TURN_JOINTS, np.newaxis, np.newaxis]
        turned = fixed + np.cos(theta) * cos_term + np.sin(theta) * sin_term
        local = dict(zip(TURNING_LINKS, turned.swapaxes(0, 1)))
        chain = np.empty((len(LINKS) + 1, q.shape[0], 3, 3))
        chain[0] = _I3
        for k, link in enumerate(LINKS):
            np.matmul(chain[k], local.get(k, link.fixed_rotation), out=chain[k + 1])
        return chain

    def _small_pose_entry(self, q) -> '_PoseEntry | None':
        """Return the kept entry of joints ``q`` (a new one if they changed), None if large."""
        if len(q) > POSE_CACHE_ROWS:
            return None
        key = q.tobytes()
        entry = self._pose_cache
        if entry is None or entry.key != key:
            # One assignment, so another thread sees the old entry or the new one, whole.
            entry = self._pose_cache = _PoseEntry(key)
        return entry

    def _single_pose(self, q) -> 'tuple | None':
        """Return :func:`one_pose` of (N, 6) ``q`` if N is 1 and q is finite (kept); else None."""
        if len(q) != 1:
            return None
        row = q[0].tolist()
        if not all(map(math.isfinite, row)):
            return None   # the arrays give NaN where math.cos of an infinity raises
        entry = self._small_pose_entry(q)
        if entry.one is None:
            entry.one = one_pose(row)
        return entry.one

    def position_model(self, joints, frames=None):
        """
        Return ``(A, b)`` with ``position = A @ params + b``.

        ``frames`` (from :meth:`frames` of the same joints) saves composing them again.

        Returns
        -------
        A : ndarray, shape (N, 3, 11)
            The exact derivative of the mast-end position with respect to the parameters.
        b : ndarray, shape (N, 3)
            The part of the position that does not depend on the parameters (boom extension).

        """
        q = check_joints(joints, len(JOINT_NAMES))
        entry = self._small_pose_entry(q)
        if entry is not None and entry.model is not None:
            return entry.model
        frames = self.frames(q) if frames is None else frames
        # Parameter p moves its link's translation along one axis of the link's parent frame:
        # its column of A is that column of the parent rotation.
        parents = frames.parent_rotations
        design = np.ascontiguousarray(
            parents[PARAMETER_LINKS, :, :, PARAMETER_AXES].transpose(1, 2, 0))
        offset = np.zeros((q.shape[0], 3))
        for k in SLIDING_LINKS:
            link = LINKS[k]
            offset += (parents[k] @ np.asarray(link.slide_axis)) * q[:, link.joint, np.newaxis]
        if entry is not None:
            _read_only(design, offset)
            entry.model = (design, offset)
        return design, offset

    def position(self, joints, params=None) -> np.ndarray:
        """
        Compute mast-end positions in the base frame, metres.

        ``params`` of shape (11,) gives an (N, 3) result; (M, 11) gives (M, N, 3).
        """
        params = self.design_parameters if params is None else check_parameters(params)
        q = check_joints(joints, len(JOINT_NAMES))
        pose = self._single_pose(q) if params.ndim == 1 else None
        if pose is not None:
            return np.array([position_of_one(pose, params.tolist())])
        design, offset = self.position_model(q)
        if params.ndim == 1:
            return design @ params + offset
        return np.einsum('nij,mj->mni', design, params) + offset

    def rotation(self, joints) -> np.ndarray:
        """Return the mast-end orientation (N, 3, 3) in the base frame (parameter-free)."""
        return self.frames(joints).rotations[-1]

    def transform(self, joints, params=None) -> np.ndarray:
        """Return the base-to-tool transforms ``T_T^B`` of Eq. 1, shape (N, 4, 4)."""
        params = self.design_parameters if params is None else check_parameters(params)
        if params.ndim != 1:
            raise ShapeError('transform: params must have shape (11,)')
        q = check_joints(joints, len(JOINT_NAMES))
        pose = self._single_pose(q)
        if pose is not None:
            (rx, ry, rz), (x, y, z) = pose[2], position_of_one(pose, params.tolist())
            return np.array([[[rx[0], ry[0], rz[0], x], [rx[1], ry[1], rz[1], y],
                              [rx[2], ry[2], rz[2], z], [0.0, 0.0, 0.0, 1.0]]])
        frames = self.frames(q)
        design, offset = self.position_model(q, frames)
        out = np.zeros((q.shape[0], 4, 4))
        out[:, :3, :3] = frames.rotations[-1]
        out[:, :3, 3] = design @ params + offset
        out[:, 3, 3] = 1.0
        return out

    def link_transforms(self, joints, params=None) -> np.ndarray:
        """
        Return each link's local transform ``T_i^{i-1}``, shape (7, N, 4, 4).

        Models that insert extra transforms between links (the twin's deflections) use them.
        """
        params = self.design_parameters if params is None else check_parameters(params)
        q = check_joints(joints, len(JOINT_NAMES))
        n = q.shape[0]
        out = np.zeros((len(LINKS), n, 4, 4))
        out[:, :, 3, 3] = 1.0
        for k, link in enumerate(LINKS):
            translation = np.broadcast_to(self._selectors[k] @ params, (n, 3)).copy()
            if link.slide_axis:
                translation += np.asarray(link.slide_axis) * q[:, link.joint, np.newaxis]
                out[k, :, :3, :3] = link.fixed_rotation
            elif link.joint >= 0:
                out[k, :, :3, :3] = link.fixed_rotation @ rot_z(q[:, link.joint])
            else:
                out[k, :, :3, :3] = link.fixed_rotation
            out[k, :, :3, 3] = translation
        return out

    def parameter_jacobian(self, joints) -> np.ndarray:
        """Return d position / d params, shape (N, 3, 11); exact because the model is affine."""
        return self.position_model(joints)[0]

    def joint_jacobian(self, joints, params=None) -> np.ndarray:
        """
        Return the geometric Jacobian (N, 6, 6): rows vx..wz, columns the joints.

        Linear rows are d position / d q (m/rad, or m/m for the boom extension); angular rows
        the base-frame angular velocity per unit joint rate.
        """
        params = self.design_parameters if params is None else check_parameters(params)
        q = check_joints(joints, len(JOINT_NAMES))
        frames = self.frames(q)
        # Origins of every frame: cumulative sum of the rotated translations.
        origins = np.zeros((q.shape[0], 3))
        origin_after = []
        for k, link in enumerate(LINKS):
            parent = frames.parent_rotations[k]
            step = parent @ (self._selectors[k] @ params)
            if link.slide_axis:
                step = step + (parent @ np.asarray(link.slide_axis)) * q[:, link.joint, None]
            origins = origins + step
            origin_after.append(origins)
        tip = origin_after[-1]
        jac = np.zeros((q.shape[0], 6, len(JOINT_NAMES)))
        for k, link in enumerate(LINKS):
            if link.joint < 0:
                continue
            if link.slide_axis:
                jac[:, :3, link.joint] = frames.parent_rotations[k] @ np.asarray(link.slide_axis)
            else:
                # Rz(theta) turns about the z axis of the frame after the link, at its origin.
                axis = frames.rotations[k][:, :, 2]
                jac[:, :3, link.joint] = np.cross(axis, tip - origin_after[k])
                jac[:, 3:, link.joint] = axis
        return jac
