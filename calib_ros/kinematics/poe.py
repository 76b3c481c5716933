# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Serial arms in product-of-exponentials form, and the Adjoint error model (Method B).

A :class:`SerialArm` holds one twist ``xi_i = (v_i, w_i)`` per joint (``w`` the unit axis and
``v = -w x q`` for a revolute joint through point ``q``; ``w = 0`` and ``v`` the direction for a
prismatic one) and the tool frame at zero, ``g_st0``: ``g_st = exp(xi_1 q_1) ... exp(xi_n q_n)
g_st0`` (Eq. 4 of the Adjoint paper). Arms come from a robot description (YAML, POE or DH) or
from the built-in roof bolter, whose Appendix-A chain has an exact POE form.

The Adjoint error model (Eq. 5-7) changes every twist to ``Ad_{exp(eta_i)} xi_i`` and the
tool frame to ``exp(eta_st) g_st0``. Because ``exp(Ad_g xi q) = g exp(xi q) g^-1``, the first-
order change of the pose is a spatial twist linear in ``H = (eta_1, ..., eta_n, eta_st)``:
:meth:`SerialArm.error_jacobian` returns it.
"""

from dataclasses import dataclass, replace

from calib_ros.errors import ConfigError, ShapeError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.kinematics.transforms import check_joints, cumulative_transforms
import numpy as np


def hat(w) -> np.ndarray:
    """Return the skew-symmetric matrices (..., 3, 3) of vectors (..., 3)."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def cross(a, b) -> np.ndarray:
    """
    Return the cross products (..., 3) of vectors ``a`` and ``b`` (..., 3), broadcast.

    ``np.cross``'s own products and differences, without its axis handling, which costs more
    than the products themselves on the few vectors of one pose.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def twist_exp(twist, angle) -> np.ndarray:
    """
    Return ``exp(hat(xi) * angle)`` (N, 4, 4) for one twist (6,) and angles (N,).

    The rotation part ``w`` may be any vector (an error twist); a unit ``w`` is a joint.
    """
    angle = np.asarray(angle, dtype=float).reshape(-1)
    return twist_exps(np.asarray(twist, dtype=float)[np.newaxis], angle[:, np.newaxis])[0]


def twist_exps(twists, angles, terms=None) -> np.ndarray:
    """
    Return ``exp(hat(xi_i) * angle_ni)`` (n, N, 4, 4) for twists (n, 6) and angles (N, n).

    All of an arm's joints at once: on one pose, a sixth of the array calls of one
    :func:`twist_exp` per joint. A twist whose ``w`` is below 1e-12 is a pure translation.
    ``terms``: :func:`twist_terms` of ``twists``, made once for an arm.
    """
    scale, K, KK, v_unit, Kv, KKv = twist_terms(twists) if terms is None else terms
    t = (np.asarray(angles, dtype=float) * scale).T[:, :, np.newaxis, np.newaxis]  # (n, N, 1, 1)
    s, c = np.sin(t), 1.0 - np.cos(t)
    out = np.zeros(t.shape[:2] + (4, 4))
    out[..., 3, 3] = 1.0
    out[..., :3, :3] = np.eye(3) + s * K + c * KK
    # Translation: (I t + (1 - cos t) K + (t - sin t) K^2) v / |w|  (Murray et al., Eq. 2.36).
    out[..., :3, 3] = (t * v_unit + c * Kv + (t - s) * KKv)[..., 0]
    return out


def twist_terms(twists) -> tuple:
    """
    Return what :func:`twist_exps` needs of twists (n, 6) whatever the angles.

    Rodrigues with the rotation angle t = |w| * angle and the unit axis k = w / |w|; with k = 0
    and |w| taken as 1 the same formulas give a translation v * angle (a prismatic joint).
    """
    twists = np.asarray(twists, dtype=float)
    v, w = twists[:, :3], twists[:, 3:]
    norm = np.linalg.norm(w, axis=1)
    turning = norm >= 1e-12
    scale = np.where(turning, norm, 1.0)
    K = hat(np.where(turning[:, np.newaxis], w / scale[:, np.newaxis], 0.0))[:, np.newaxis]
    KK = K @ K
    v_unit = (v / scale[:, np.newaxis])[:, np.newaxis, :, np.newaxis]   # (n, 1, 3, 1)
    return scale, K, KK, v_unit, K @ v_unit, KK @ v_unit


def joint_twist(kind, axis, point=None) -> np.ndarray:
    """Return the twist (6,) of a joint: about ``axis`` through ``point``, or along ``axis``."""
    axis = np.asarray(axis, dtype=float)
    if kind == 'prismatic':
        return np.concatenate([axis, np.zeros(3)])
    return np.concatenate([-np.cross(axis, point), axis])


def adjoint(g) -> np.ndarray:
    """Return the adjoint matrices (..., 6, 6) of transforms (..., 4, 4), twists as (v, w)."""
    g = np.asarray(g, dtype=float)
    R, p = g[..., :3, :3], g[..., :3, 3]
    out = np.zeros(g.shape[:-2] + (6, 6))
    out[..., :3, :3] = R
    out[..., :3, 3:] = hat(p) @ R
    out[..., 3:, 3:] = R
    return out


@dataclass
class SerialArm:
    """
    A serial arm in POE form: twists (n, 6) as (v, w), the tool frame at zero, limits.

    A revolute joint's axis ``w`` is a unit vector. A prismatic joint's ``v`` is its direction
    times its reading's scale: a reading of q moves the joint by ``|v| q``. A robot
    description's is a unit vector; a calibration identifies the scale (:meth:`with_geometry`).
    """

    name: str
    joint_names: tuple
    joint_types: tuple
    twists: np.ndarray
    g_st0: np.ndarray
    joint_limits: np.ndarray

    def __post_init__(self):
        # Copies: an arm never shares (and so never changes) a caller's or a module's arrays.
        self.twists = np.array(self.twists, dtype=float)
        self.g_st0 = np.array(self.g_st0, dtype=float)
        self.joint_limits = np.array(self.joint_limits, dtype=float)
        n = len(self.joint_names)
        if self.twists.shape != (n, 6) or self.g_st0.shape != (4, 4) or \
                self.joint_limits.shape != (n, 2) or len(self.joint_types) != n:
            raise ShapeError(f'{self.name}: expected {n} twists (n, 6), types and limits '
                             f'(n, 2) and a 4x4 g_st0; got twists {self.twists.shape}, '
                             f'limits {self.joint_limits.shape}, g_st0 {self.g_st0.shape}')
        # All the joints at once: a least-squares fit makes an arm at every evaluation.
        kinds = np.asarray(self.joint_types)
        v = np.linalg.norm(self.twists[:, :3], axis=1)
        w = np.linalg.norm(self.twists[:, 3:], axis=1)
        revolute = (kinds == 'revolute') & (np.abs(w - 1.0) > 1e-9)
        prismatic = (kinds == 'prismatic') & ((w > 1e-12) | (v < 1e-12))
        if revolute.any() or prismatic.any():
            joint = int(np.argmax(revolute | prismatic))
            name = self.joint_names[joint]
            if revolute[joint]:
                raise ConfigError(f'{self.name}: revolute joint {name} needs a unit axis w, '
                                  f'got |w| = {w[joint]:g}')
            raise ConfigError(f'{self.name}: prismatic joint {name} needs w = 0 and a '
                              'direction v')

    @property
    def n_joints(self) -> int:
        """Return the number of joints."""
        return len(self.joint_names)

    def _own_twist_terms(self) -> tuple:
        """Return :func:`twist_terms` of this arm's twists, kept while they are the same array."""
        kept = getattr(self, '_kept_terms', None)
        if kept is None or kept[0] is not self.twists:
            kept = self._kept_terms = (self.twists, twist_terms(self.twists))
        return kept[1]

    def running_products(self, joints, twists=None):
        """Return the running products P_0 = I, P_i = exp(xi_1 q_1)...exp(xi_i q_i)."""
        return self._products_and_exponentials(joints, twists)[0]

    def _products_and_exponentials(self, joints, twists=None) -> tuple:
        """Return the running products and the joints' exponentials exp(xi_i q_i)."""
        q = check_joints(joints, self.n_joints)
        if twists is None:
            exponentials = twist_exps(self.twists, q, self._own_twist_terms())
        else:
            exponentials = twist_exps(twists, q)
        products = [np.broadcast_to(np.eye(4), (q.shape[0], 4, 4))]
        for exponential in exponentials:
            products.append(products[-1] @ exponential)
        return products, exponentials

    def transform(self, joints, twists=None, g_st0=None) -> np.ndarray:
        """Return the tool poses ``g_st`` (N, 4, 4) of Eq. 4 (optionally other twists)."""
        g_st0 = self.g_st0 if g_st0 is None else g_st0
        return self.running_products(joints, twists)[-1] @ g_st0

    def position(self, joints) -> np.ndarray:
        """Return the tool positions (N, 3)."""
        return self.transform(joints)[:, :3, 3]

    def with_errors(self, H) -> tuple:
        """Return (twists, g_st0) of the arm with Adjoint errors ``H`` (n + 1, 6) applied."""
        H = np.asarray(H, dtype=float).reshape(self.n_joints + 1, 6)
        # Every error's exponential in one call: each least-squares step applies them.
        exponentials = twist_exps(H, np.ones((1, len(H))))[:, 0]
        twists = (adjoint(exponentials[:-1]) @ self.twists[:, :, np.newaxis])[..., 0]
        return twists, exponentials[-1] @ self.g_st0

    def error_jacobian(self, joints) -> np.ndarray:
        """
        Return J_H (N, 6, 6 (n + 1)): spatial pose-error twist per unit of each eta.

        ``delta = sum_i Ad_{P_(i-1)} (I - Ad_{exp(xi_i q_i)}) eta_i + Ad_{P_n} eta_st``, the
        first-order change ``(g_a g_n^-1 - I)^vee`` of the tool pose (Eq. 9-11).
        """
        return self._chain_jacobian(joints)[2]

    def _chain_jacobian(self, joints) -> tuple:
        """Return the running products, the tool poses (N, 4, 4) and J_H, in one pass."""
        products, exponentials = self._products_and_exponentials(joints)
        n = self.n_joints
        n_poses = products[0].shape[0]
        ad_products = adjoint(np.stack(products))   # (n + 1, N, 6, 6), all at once
        blocks = np.concatenate([ad_products[:n] @ (np.eye(6) - adjoint(exponentials)),
                                 ad_products[n:]])
        # Block i of (n + 1, N, 6, 6) becomes columns 6 i .. 6 i + 5 of (N, 6, 6 (n + 1)).
        jac = blocks.transpose(1, 2, 0, 3).reshape(n_poses, 6, 6 * (n + 1))
        return products, products[n] @ self.g_st0, jac

    def position_error_jacobian(self, joints) -> np.ndarray:
        """Return d(position) / dH (N, 3, 6 (n + 1)): ``[I, -hat(p)]`` of the spatial twist."""
        return self.position_and_error_jacobian(joints)[1]

    def position_and_error_jacobian(self, joints) -> tuple:
        """Return the tool positions (N, 3) and :meth:`position_error_jacobian`, in one pass."""
        return self._position_jacobian(joints)[1:]

    def _position_jacobian(self, joints) -> tuple:
        """Return the running products, the tool positions and d(position) / dH, in one pass."""
        products, poses, jac = self._chain_jacobian(joints)
        p = poses[:, :3, 3]
        return products, p, jac[:, :3, :] - hat(p) @ jac[:, 3:, :]

    @property
    def prismatic_joints(self) -> np.ndarray:
        """Return the indices of the prismatic joints: each one's scale is a geometry error."""
        return np.flatnonzero(np.asarray(self.joint_types) == 'prismatic')

    @property
    def reading_scales(self) -> np.ndarray:
        """Return each prismatic joint's reading scale (k,): its twist's length, 1 nominal."""
        return np.linalg.norm(self.twists[self.prismatic_joints, :3], axis=1)

    def with_geometry(self, errors) -> 'SerialArm':
        """
        Return the arm with geometry ``errors`` (6 (n + 1) + k,) applied.

        They are the Adjoint errors (:meth:`with_errors`), then the relative scale errors
        ``s`` of the k prismatic joints: each one's twist becomes ``(1 + s) xi``, its reading
        ``q`` moving it by ``(1 + s) q``. The Adjoint errors turn twists and keep their lengths,
        so a scale is a geometry of its own: a linear sensor's gain.
        """
        errors = np.asarray(errors, dtype=float).reshape(-1)
        size, scaled = 6 * (self.n_joints + 1), self.prismatic_joints
        if errors.size != size + scaled.size:
            raise ShapeError(f'{self.name}: expected {size + scaled.size} geometry errors '
                             f'(6 per joint and the tool, one per prismatic joint), got '
                             f'{errors.size}')
        twists, g_st0 = self.with_errors(errors[:size])
        twists[scaled] *= (1.0 + errors[size:])[:, np.newaxis]
        return replace(self, twists=twists, g_st0=g_st0)

    def position_and_geometry_jacobian(self, joints) -> tuple:
        """
        Return the tool positions (N, 3) and d(position) / d(geometry errors) (N, 3, p).

        The columns are :meth:`with_geometry`'s errors: the Adjoint errors'
        (:meth:`position_error_jacobian`), then each prismatic joint's scale, whose change
        moves the tool along the joint's direction in space by its reading, ``R_(j-1) v_j q_j``.
        """
        products, p, adjoint_columns = self._position_jacobian(joints)
        q = check_joints(joints, self.n_joints)
        scales = [products[j][:, :3, :3] @ self.twists[j, :3] * q[:, j, np.newaxis]
                  for j in self.prismatic_joints]
        return p, np.concatenate([adjoint_columns, np.stack(scales, axis=2) if scales
                                  else np.zeros((len(q), 3, 0))], axis=2)

    def geometry_jacobian(self, joints) -> np.ndarray:
        """Return d(position) / d(geometry errors) (N, 3, 6 (n + 1) + k) of the arm."""
        return self.position_and_geometry_jacobian(joints)[1]


def with_tool_offset(arm: SerialArm, tool) -> SerialArm:
    """Return ``arm`` with its tool frame moved by ``tool`` (3,) m along its own axes."""
    g_st0 = arm.g_st0.copy()
    g_st0[:3, 3] += g_st0[:3, :3] @ np.asarray(tool, dtype=float)
    return replace(arm, g_st0=g_st0)


def roof_bolter_arm(kinematics=None) -> SerialArm:
    """Return the Appendix-A roof bolter as a POE arm (design parameters by default)."""
    kinematics = kinematics or RoofBolterKinematics()
    frames = cumulative_transforms(
        kinematics.link_transforms(np.zeros((1, kinematics.n_joints))))[:, 0]
    twists = []
    for index, kind in enumerate(kinematics.joint_types):
        if kind == 'revolute':
            # Each revolute joint turns about the z axis of the frame after its link.
            twists.append(joint_twist(kind, frames[index][:3, 2], frames[index][:3, 3]))
        else:
            # The boom extension slides along x of the frame before its link.
            twists.append(joint_twist(kind, frames[index - 1][:3, 0]))
    return SerialArm(kinematics.name, kinematics.joint_names, kinematics.joint_types,
                     np.array(twists), frames[-1], kinematics.joint_limits)


#: KUKA LBR iiwa 7 R800: nominal twists of the Adjoint paper's Table 1 (mm there, m here).
IIWA7_TWISTS = np.array([
    [0.0, 0, 0, 0, 0, 1], [-0.340, 0, 0, 0, 1, 0], [0.0, 0, 0, 0, 0, 1],
    [0.740, 0, 0, 0, -1, 0], [0.0, 0, 0, 0, 0, 1], [-1.140, 0, 0, 0, 1, 0],
    [0.0, 0, 0, 0, 0, 1]])
#: The iiwa's joint limits (rad), from its data sheet: +-170, 120, 170, 120, 170, 120, 175 deg.
IIWA7_LIMITS = np.radians(np.array([170, 120, 170, 120, 170, 120, 175], dtype=float))


def iiwa7_arm() -> SerialArm:
    """Return the KUKA LBR iiwa 7 R800 with the nominal parameters of the Adjoint paper."""
    g_st0 = np.eye(4)
    g_st0[2, 3] = 1.266
    return SerialArm('kuka_lbr_iiwa_7_r800', tuple(f'a{i}' for i in range(1, 8)),
                     ('revolute',) * 7, IIWA7_TWISTS, g_st0,
                     np.column_stack([-IIWA7_LIMITS, IIWA7_LIMITS]))


def minimum_norm_errors(arm: SerialArm, joints, measured, position_only=True) -> np.ndarray:
    """
    Return per-pose error parameters H_i (N, 6 (n + 1)) of Eq. 12.

    ``H_i = J_i^T (J_i J_i^T)^-1 dg_i``: the smallest error parameters that explain pose i's
    deviation to first order. With position-only measurements (``measured`` (N, 3)) the tool's
    rotation errors cannot be seen and are left out (zero); with full poses (N, 4, 4) the
    deviation is the spatial twist of ``g_a g_n^-1``.
    """
    q = check_joints(joints, arm.n_joints)
    measured = np.asarray(measured, dtype=float)
    n_params = 6 * (arm.n_joints + 1)
    if position_only:
        if measured.shape != (q.shape[0], 3):
            raise ShapeError(f'measured: expected ({q.shape[0]}, 3) positions, got '
                             f'{measured.shape}')
        jac = arm.position_error_jacobian(q)
        keep = np.ones(n_params, dtype=bool)
        keep[-3:] = False          # the tool's rotation errors: not observable from positions
        deviation = measured - arm.position(q)
    else:
        if measured.shape != (q.shape[0], 4, 4):
            raise ShapeError(f'measured: expected ({q.shape[0]}, 4, 4) poses, got '
                             f'{measured.shape}')
        jac = arm.error_jacobian(q)
        keep = np.ones(n_params, dtype=bool)
        deviation = _pose_deviation(measured, arm.transform(q))
    reduced = jac[:, :, keep]
    gram = reduced @ np.swapaxes(reduced, 1, 2)
    solved = np.linalg.solve(gram, deviation[:, :, None])[:, :, 0]
    H = np.zeros((q.shape[0], n_params))
    H[:, keep] = np.einsum('nij,ni->nj', reduced, solved)
    return H


def _pose_deviation(actual, nominal) -> np.ndarray:
    """Return the spatial twists (N, 6) of ``actual @ inv(nominal)`` (Eq. 13-15, first order)."""
    relative = actual @ np.linalg.inv(nominal)
    rotation = relative[:, :3, :3]
    cos = np.clip((np.trace(rotation, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    scale = np.where(angle > 1e-9, angle / (2.0 * np.sin(np.maximum(angle, 1e-12))), 0.5)
    skew = (rotation - np.swapaxes(rotation, 1, 2)) * scale[:, None, None]
    omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    # The translation part of the twist: p_rel = v + w x 0 at first order (point at origin).
    return np.hstack([relative[:, :3, 3], omega])
