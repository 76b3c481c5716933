# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The once-per-turn reading errors' stage of the serial arms' least squares (``lm``, ``lm-relm``).

A revolute joint whose encoder or gear runs eccentric reads ``q`` for ``q + a sin q + b cos q``
(:mod:`calib_ros.kinematics.joint_readings`). A residual learner sees such an error only
inside the trained ranges and fades it out beyond them; fitted with the geometry, the term
carries wherever the joint turns. Fitted unregularized it ruins the fit (``b cos q`` is nearly
the joint's zero over a range of a radian or two), so it carries a Gaussian prior of
standard deviation ``READING_STDS``, and the stage gate chooses among them and none:

* **Judged** as the constant errors' candidates are (:class:`~calib_ros.methods.stage_cv.
  LinearizedGate`): the chosen constant errors and the terms, linearized at the identified
  arm, by leave-one-pose-out CV and on the extrapolation folds, paired
  (:func:`~calib_ros.methods.selection.choose`; none is kept unless a prior is clearly
  better).
* **Fitted** in two steps: the terms from that linear problem (where the geometry moves with
  them, and takes the part of ``b cos q`` a joint's zero can), then the constant errors again,
  at the readings the terms correct.
* Joints the training poses barely moved
  (:data:`~calib_ros.methods.extrapolation.TRUSTED_COVERAGE`) carry no term: nothing tells
  their term from their zero.
"""

from calib_ros.kinematics.joint_readings import OncePerTurn
from calib_ros.methods.constant_errors import Prior
from calib_ros.methods.extrapolation import narrow_joint_range
from calib_ros.methods.identifiability import STRUCTURAL_TOLERANCE
from calib_ros.methods.joint_space import joint_jacobian
from calib_ros.methods.selection import choose
from calib_ros.methods.stage_cv import constant_fit, LinearizedGate, StageMemory
import numpy as np
from scipy.linalg import block_diag

#: The standard deviations (rad) of the terms' prior that the gate chooses among: from what
#: a good encoder's mounting is off by (0.3 mrad) to a worn gear's (3 mrad).
READING_STDS = (3e-4, 1e-3, 3e-3)
#: The gate's name of the candidate without terms.
NO_TERMS = 'none'


def reading_label(std) -> str:
    """Return how the gate names a prior: 'prior 1 mrad'."""
    return f'prior {std * 1e3:g} mrad'


def fitted_readings(stages, arm, joints, measured, estimate_base, estimate_tool,
                    sessions=None, memory=None, **fit_settings) -> tuple:
    """
    Return ``(terms, fit, gate)`` of the once-per-turn stage on top of ``stages``.

    ``stages`` are :func:`~calib_ros.methods.stage_cv.fitted_stages`' on the same samples
    and settings; its compliance is used where its gate kept it. ``terms`` (an
    :class:`OncePerTurn`) and ``fit`` (the constant errors refitted at the corrected readings)
    are None where the gate kept no terms; ``gate`` holds every candidate's figures, ``chosen``
    and ``kept``, or is None where no joint can carry a term or the constant errors were not
    kept. Remembered by ``memory`` (a :class:`~calib_ros.methods.stage_cv.StageMemory`; None:
    one of this call's own): ``lm`` and ``lm-relm`` in auto's race share it.
    """
    memory = StageMemory() if memory is None else memory
    sessions = None if sessions is None else np.ascontiguousarray(sessions)
    return memory(
        lambda: _fit_readings(stages, arm, joints, measured, estimate_base, estimate_tool,
                              sessions, memory, fit_settings),
        'readings', arm.twists, arm.g_st0, joints, measured,
        np.zeros(0) if sessions is None else sessions,
        (estimate_base, estimate_tool, sorted(fit_settings.items()),
         stages.stage_cv['chosen'], stages.stage_cv['compliance_kept']))


def _fit_readings(stages, arm, joints, measured, estimate_base, estimate_tool, sessions,
                  memory, fit_settings) -> tuple:
    gate = stages.stage_cv
    narrow = narrow_joint_range(arm, joints).narrow
    terms = OncePerTurn(arm, [joint for joint, kind in enumerate(arm.joint_types)
                              if kind == 'revolute' and not narrow[joint]])
    if 'constant_errors' not in gate['kept'] or not terms.joints:
        return None, None, None
    loaded = gate['compliance_kept']
    fit = stages.loaded if loaded else stages.constant
    local = stages.base.inverse().apply(measured)
    linear = LinearizedGate(stages.nominal, joints, local, estimate_base, estimate_tool,
                            fit_settings.get('fixed', ()), sessions)
    at = joints + fit.compliance.delta(joints) if loaded else joints
    columns, penalty, residual = linear.problem(fit.arm, gate['geometry'], fit.prior_noise,
                                                gate['prior_std'], at=at)
    design = terms.design(joints, joint_jacobian(fit.arm.position, at))
    problems, steps = {NO_TERMS: (columns, penalty, residual)}, {}
    extended = np.hstack([columns, design])
    for std in READING_STDS:
        label = reading_label(std)
        weighted = block_diag(penalty, Prior.weight_of(fit.prior_noise, std) ** 2
                              * np.eye(design.shape[1]))
        # The held-out errors are the linear fit's: judged on what it leaves.
        steps[label] = np.linalg.pinv(extended.T @ extended + weighted,
                                      rcond=STRUCTURAL_TOLERANCE, hermitian=True) @ (
            extended.T @ residual)
        problems[label] = (extended, weighted, residual - extended @ steps[label])
    pose_cv, extrapolation_cv = {}, {}
    for label, problem in problems.items():
        pose_cv[label], beyond = linear.held_out(problem)
        if beyond is not None:
            extrapolation_cv[label] = beyond
    chosen, vetoed = choose(pose_cv, extrapolation_cv, order=list(problems))
    readings_gate = {
        'chosen': chosen, 'kept': chosen not in (None, NO_TERMS),
        'joints': [arm.joint_names[joint] for joint in terms.joints],
        'candidates': [{'candidate': label, 'cv_rmse': pose_cv[label][0],
                        'extrapolation_rmse': extrapolation_cv[label][0]
                        if label in extrapolation_cv else None,
                        'vetoed': vetoed.get(label)} for label in problems]}
    if not readings_gate['kept']:
        return None, None, readings_gate
    terms.coef_ = steps[chosen][-design.shape[1]:].reshape(-1, 2)
    refit = constant_fit(stages.nominal, terms.corrected(joints), local, fit_settings, memory,
                         compliance=loaded, prior_std=gate['prior_std'],
                         flat_prior=linear.flat,
                         full=gate['geometry'] == 'full')
    if refit.rmse > fit.rmse:
        # The terms came from a linear problem; a refit that trains worse than none (the
        # poses cannot tell the terms from the geometry) is not kept.
        readings_gate['kept'] = False
        return None, None, readings_gate
    return terms, refit, readings_gate
