# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Nonlinear least-squares identification of the roof bolter over an extended parameter set.

The parameters (SI) are the eleven of Appendix A (a..h, x6, y6, z6), a zero offset per joint
sensor and the boom-extension sensor's scale error: the actual joints are
``q = q_read + offset`` and ``d3 = (1 + scale) d3_read + offset_3``. Optionally six more
give the base-from-tracker transform, for points measured in the tracker's own frame:
``p_tracker = R(r) p_base + t`` with ``r`` a rotation vector (rad) and ``t`` in metres.
Any subset is identified (a mask), within bounds, by scipy's ``least_squares``
(Levenberg-Marquardt, or trust-region reflective with bounds or a robust loss), with the
analytic Jacobian.

Before the fit, the identification Jacobian at the start point says what the poses can
identify: its rank and condition number (columns scaled to unit norm), and the parameters
that lie in its null space are named and held at their start values. After the fit the
covariance ``s^2 (J^T J)^-1`` gives each parameter's standard deviation and the correlations.
"""

from calib_ros.errors import CalibrationError, ConfigError
from calib_ros.kinematics.poe import hat
from calib_ros.kinematics.registration import fit_rigid_transform, RigidTransform
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.identifiability import identifiability
import numpy as np
from scipy.optimize import least_squares, OptimizeResult
from scipy.spatial.transform import Rotation

JOINT_OFFSET_NAMES = ('offset_boom_swing', 'offset_boom_lift', 'offset_boom_extension',
                      'offset_mast_pitch', 'offset_mast_swing', 'offset_mast_roll')
EXTENDED_NAMES = (*RoofBolterKinematics().parameter_names, *JOINT_OFFSET_NAMES,
                  'scale_boom_extension')
#: The base-from-tracker transform: a rotation vector (rad), then a translation (m).
BASE_NAMES = ('base_rx', 'base_ry', 'base_rz', 'base_x', 'base_y', 'base_z')
#: The default identified set: every parameter, the sensor scale too. What the poses cannot
#: tell apart (the scale from the extension's offset, where the extensions barely spread) the
#: identifiability analysis holds at its design value, and the stage gate judges the rest.
DEFAULT_IDENTIFIED = EXTENDED_NAMES
#: How far from the design values the fit may go: lengths (m), offsets (rad or m), scale,
#: and the base's rotation (rad) and translation (m) from their registered start.
BOUNDS = {'length': 0.5, 'offset': 0.2, 'scale': 0.1, 'base_rotation': 0.2,
          'base_translation': 0.5}
SOLVERS = ('lm', 'trf')
LOSSES = ('linear', 'soft_l1', 'huber', 'cauchy')


class ExtendedModel:
    """
    The roof bolter's position as a function of the extended parameters and the readings.

    Parameters
    ----------
    kinematics : RoofBolterKinematics, optional
    base : (6,) array_like, optional
        The start (design) value of the base-from-tracker transform, a rotation vector and a
        translation; with it the model has the six :data:`BASE_NAMES` parameters too and
        gives positions in the tracker's frame. See :func:`registered_base`.

    """

    def __init__(self, kinematics=None, base=None):
        self.kinematics = kinematics or RoofBolterKinematics()
        self.has_base = base is not None
        self.names = EXTENDED_NAMES + (BASE_NAMES if self.has_base else ())
        self.design = np.concatenate([self.kinematics.design_parameters, np.zeros(7)]
                                     + ([np.asarray(base, dtype=float)] if self.has_base
                                        else []))

    def actual_joints(self, readings, theta) -> np.ndarray:
        """Return the actual joints (N, 6) for sensor readings and parameters ``theta``."""
        joints = readings + theta[11:17]
        joints[:, 2] += theta[17] * readings[:, 2]
        return joints

    def base_transform(self, theta) -> RigidTransform:
        """Return the base-from-tracker transform of ``theta`` (the identity without one)."""
        if not self.has_base:
            return RigidTransform(np.eye(3), np.zeros(3))
        return RigidTransform(Rotation.from_rotvec(theta[18:21]).as_matrix(), theta[21:24])

    def position(self, readings, theta) -> np.ndarray:
        """Return the mast-end positions (N, 3) m, in the tracker's frame if there is a base."""
        base_frame = self.kinematics.position(self.actual_joints(readings, theta), theta[:11])
        return self.base_transform(theta).apply(base_frame) if self.has_base else base_frame

    def jacobian(self, readings, theta) -> np.ndarray:
        """Return d(position)/d(theta) (N, 3, 18 or 24), analytic."""
        joints = self.actual_joints(readings, theta)
        design, offset = self.kinematics.position_model(joints)
        # The linear rows of the geometric Jacobian: d position / d joint.
        joint_jacobian = self.kinematics.joint_jacobian(joints, theta[:11])[:, :3, :]
        scale = joint_jacobian[:, :, 2:3] * readings[:, None, 2:3]
        jacobian = np.concatenate([design, joint_jacobian, scale], axis=2)
        if not self.has_base:
            return jacobian
        rotation = self.base_transform(theta).rotation
        base_frame = design @ theta[:11] + offset   # the position, as kinematics.position
        # R(r + dr) p = R p - R [p]x J_r(r) dr, with J_r the right Jacobian of SO(3).
        turn = -rotation @ hat(base_frame) @ _right_jacobian(theta[18:21])
        shift = np.broadcast_to(np.eye(3), turn.shape)
        return np.concatenate([rotation @ jacobian, turn, shift], axis=2)

    def bounds(self) -> tuple:
        """Return the lower and upper limits, (18,) or (24,) each, around the design values."""
        width = np.array([BOUNDS['length']] * 11 + [BOUNDS['offset']] * 6 + [BOUNDS['scale']]
                         + ([BOUNDS['base_rotation']] * 3 + [BOUNDS['base_translation']] * 3
                            if self.has_base else []))
        return self.design - width, self.design + width


def registered_base(kinematics, readings, measured) -> np.ndarray:
    """
    Return the rigid fit of the design model's points to ``measured`` as a (6,) base start.

    The rotation vector and translation of :class:`ExtendedModel`'s ``base``: the nominal
    registration, from which least squares refines the base with everything else.
    """
    transform, _ = fit_rigid_transform(
        kinematics.position(check_joints(readings, kinematics.n_joints)), measured)
    return np.concatenate([Rotation.from_matrix(transform.rotation).as_rotvec(),
                           transform.translation])


def _right_jacobian(rotation_vector) -> np.ndarray:
    """Return the right Jacobian (3, 3) of SO(3) at a rotation vector."""
    angle = np.linalg.norm(rotation_vector)
    skew = hat(np.asarray(rotation_vector, dtype=float))
    if angle < 1e-6:
        return np.eye(3) - skew / 2.0
    return (np.eye(3) - (1.0 - np.cos(angle)) / angle ** 2 * skew
            + (angle - np.sin(angle)) / angle ** 3 * skew @ skew)


def minimize_lm(model: ExtendedModel, readings, measured, identified=DEFAULT_IDENTIFIED,
                x0=None, solver='trf', loss='linear', f_scale=1e-3):
    """
    Identify the ``identified`` parameters; return scipy's OptimizeResult.

    Its fields: ``x`` (all the model's parameters), ``std`` and ``correlation`` (of the
    identified ones), ``identifiability``, ``rmse``, ``nfev``, ``success``, ``message``,
    ``residuals`` (N, 3) m, ``method`` (the solver), and ``identified`` (the names actually
    fitted: unidentifiable ones are held).
    """
    readings = check_joints(readings, model.kinematics.n_joints)
    measured = np.asarray(measured, dtype=float)
    if solver not in SOLVERS or loss not in LOSSES:
        raise ConfigError(f'solver in {SOLVERS} and loss in {LOSSES} required; got '
                          f'{solver!r}, {loss!r}')
    unknown = [name for name in identified if name not in model.names]
    if unknown:
        raise ConfigError(f'identified: unknown parameters {unknown}; known: {model.names}')
    start = model.design.copy() if x0 is None else np.asarray(x0, dtype=float).copy()
    mask = np.array([name in identified for name in model.names])
    analysis = identifiability(model.jacobian(readings, start)[:, :, mask].reshape(-1, mask.sum()),
                               [n for n, m in zip(model.names, mask) if m])
    mask &= np.array([name not in analysis.unidentifiable for name in model.names])
    free = np.flatnonzero(mask)
    if len(measured) * 3 <= free.size:
        raise CalibrationError(f'{len(measured)} samples cannot identify {free.size} parameters')
    lower, upper = model.bounds()

    def unpack(x):
        theta = start.copy()
        theta[free] = x
        return theta

    def residuals(x):
        return (model.position(readings, unpack(x)) - measured).reshape(-1)

    def jacobian(x):
        return model.jacobian(readings, unpack(x))[:, :, free].reshape(-1, free.size)

    # LM takes no bounds and no robust loss: with either, the trust-region reflective solver.
    method = solver if loss == 'linear' else 'trf'
    kwargs = {} if method == 'lm' else {
        'bounds': (lower[free], upper[free]), 'loss': loss, 'f_scale': f_scale}
    solution = least_squares(residuals, np.clip(start[free], lower[free], upper[free]),
                             jac=jacobian, method=method, x_scale='jac', **kwargs)
    theta = unpack(solution.x)
    residual = solution.fun.reshape(-1, 3)
    jac = solution.jac
    dof = max(residual.size - free.size, 1)
    variance = float(np.sum(residual ** 2) / dof)
    covariance = variance * np.linalg.pinv(jac.T @ jac)
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    correlation = covariance / np.outer(np.where(std > 0, std, 1), np.where(std > 0, std, 1))
    return OptimizeResult(x=theta, identified=tuple(model.names[i] for i in free), std=std,
                          correlation=correlation, identifiability=analysis,
                          rmse=float(np.sqrt(np.sum(residual ** 2) / len(residual))),
                          nfev=int(solution.nfev), success=bool(solution.success),
                          message=str(solution.message), residuals=residual, method=method)
