# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Joint compliance under gravity: the non-geometric term of the least-squares calibration.

A revolute joint under load turns by its torque over its stiffness, ``dq_j = tau_j / K_j``.
The torque is the moment about the joint's axis of the weights of the links beyond it.
Their masses and centres are rarely known (a URDF's inertials are rough, when it has
them), but the moment is linear in each link's mass ``m_k`` and first moment ``m_k r_k``
(its centre ``r_k`` in the link's own frame):

    tau_jk(q) = w_j . ((m_k (t_k - a_j) + R_k m_k r_k) x g)

with ``w_j``, ``a_j`` joint j's axis and a point of it, ``(R_k, t_k)`` link k's motion and
``g`` the unit gravity direction in the arm's base frame (-z, REP 103). So

    dq_j(q) = sum_k sum_c c_jkc f_jkc(q),    f_jkc in {w_j . ((t_k - a_j) x g),
                                                        w_j . ((R_k e_c) x g)}

is linear in the compliances ``c`` (``m_k |g| / K_j`` and ``m_k r_kc |g| / K_j``: rad per m
and rad). Least squares identifies them with the constant errors, through the arm's joint
Jacobian (:func:`~calib_ros.methods.constant_errors.fit_constant_errors`).
The features come from the nominal arm, so the model file holds the coefficients only.
The link after the last joint carries the target and its mount. Prismatic joints have no
term.
"""

from calib_ros.kinematics.poe import SerialArm
import numpy as np

#: Gravity's direction in the arm's base frame (REP 103: z up). A ceiling-mounted arm is the
#: same model with the coefficients' signs flipped; a wall-mounted one needs its own.
GRAVITY = np.array([0.0, 0.0, -1.0])
#: The load components of a link: its mass, and its first moment along its frame's axes.
COMPONENTS = ('m', 'mx', 'my', 'mz')
#: A term whose feature stays below this (m, or 1 for a first moment) over the training
#: poses is left out: a joint whose axis is along gravity there, as a vertical first axis
#: always is, or a first moment along the joint's own axis.
MIN_LEVER = 1e-3


def compliance_terms(arm: SerialArm) -> list:
    """Return every (joint, link, component): link ``k`` is the one joint k - 1 moves."""
    return [(joint, link, component)
            for joint, kind in enumerate(arm.joint_types) if kind == 'revolute'
            for link in range(joint + 1, arm.n_joints + 1)
            for component in range(len(COMPONENTS))]


def load_features(arm: SerialArm, joints, terms) -> np.ndarray:
    """Return the unit moments ``f`` (N, len(terms)) of the module docstring."""
    # All terms at once: the calibrator calls this for every joint state it corrects.
    products = np.stack(arm.running_products(joints))   # (n + 1, N, 4, 4)
    rotations, origins = products[..., :3, :3], products[..., :3, 3]
    axes = np.einsum('jnab,jb->jna', rotations[:-1], arm.twists[:, 3:])
    # The axis point nearest the origin, w x v for a unit revolute twist (v = -w x a).
    anchors = np.einsum('jnab,jb->jna', rotations[:-1],
                        np.cross(arm.twists[:, 3:], arm.twists[:, :3])) + origins[:-1]
    joint, link, component = np.asarray(terms, dtype=int).reshape(-1, 3).T
    # A mass: the lever from the joint's axis to the link's origin; a first moment: the
    # link's own axis ``component - 1``.
    vectors = np.where((component == 0)[:, None, None], origins[link] - anchors[joint],
                       rotations[link, :, :, np.maximum(component - 1, 0)])
    return np.einsum('tni,tni->nt', axes[joint], np.cross(vectors, GRAVITY))


class JointCompliance:
    """
    ``dq(q)`` of the module docstring, for the terms of ``arm`` that the poses load.

    :func:`~calib_ros.methods.constant_errors.fit_constant_errors` identifies ``coef_`` together
    with the constant errors; ``delta(joints)`` is dq.
    """

    def __init__(self, arm: SerialArm, terms=None):
        self.arm = arm
        self.terms = compliance_terms(arm) if terms is None else [tuple(t) for t in terms]
        self.coef_ = np.zeros(len(self.terms))

    def loaded_by(self, joints) -> 'JointCompliance':
        """Return the compliance of the terms that ``joints`` load (:data:`MIN_LEVER`)."""
        if not self.terms:
            return self
        size = np.abs(load_features(self.arm, joints, self.terms)).max(axis=0)
        return JointCompliance(self.arm, [term for term, largest in zip(self.terms, size)
                                          if largest >= MIN_LEVER])

    def design(self, joints, jacobian) -> np.ndarray:
        """Return d position / d coef (3N, terms) through the joint Jacobian (N, 3, n)."""
        if not self.terms:
            return np.zeros((3 * len(joints), 0))
        features = load_features(self.arm, joints, self.terms)
        return (jacobian[:, :, self._joints()] * features[:, None, :]).reshape(
            -1, len(self.terms))

    def _joints(self) -> np.ndarray:
        """Return the joint each term turns (terms,)."""
        return np.array([joint for joint, _, _ in self.terms], dtype=int)

    def delta(self, joints) -> np.ndarray:
        """Return dq (N, n) rad at the readings (zero for the joints without a term)."""
        if not self.terms:
            return np.zeros((len(joints), self.arm.n_joints))
        turns = np.eye(self.arm.n_joints)[self._joints()]   # (terms, n): each term's joint
        return (load_features(self.arm, joints, self.terms) * self.coef_) @ turns

    def names(self) -> list:
        """Return each term's name: ``c[joint_2|joint_3.mx]`` for the link joint_3 moves."""
        return [f'c[{self.arm.joint_names[joint]}|{self.arm.joint_names[link - 1]}.'
                f'{COMPONENTS[component]}]' for joint, link, component in self.terms]

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'terms': [list(term) for term in self.terms], 'names': self.names(),
                'coef': self.coef_.tolist()}

    @classmethod
    def from_dict(cls, arm, state) -> 'JointCompliance':
        """Rebuild from :meth:`to_dict` output (KeyError or ValueError if malformed)."""
        allowed = set(compliance_terms(arm))
        terms = [tuple(int(part) for part in term) for term in state['terms']]
        if not set(terms) <= allowed:
            raise ValueError(f'compliance terms {sorted(set(terms) - allowed)} are not '
                             f'(revolute joint, later link, component) of {arm.name}')
        model = cls(arm, terms)
        model.coef_ = np.asarray(state['coef'], dtype=float)
        if model.coef_.shape != (len(terms),) or not np.all(np.isfinite(model.coef_)):
            raise ValueError(f'compliance: expected {len(terms)} finite coefficients')
        return model
