# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The report's sentences that several methods share: units, identifiability, stages kept.

Each method says its own lines (``summary_lines``, :mod:`calib_ros.methods.contract`); these
are the ones it builds them from. Figures are printed in mm, mrad and per mille.
"""

from calib_ros.methods.lm import BASE_NAMES
from calib_ros.metrics import MM

#: The parameters that are angles (the rest are lengths, and the extension scale); their
#: SI values times 1000 are mrad (angles), mm (lengths) and per mille (the scale).
ANGLE_PARAMETERS = ('offset_boom_swing', 'offset_boom_lift', 'offset_mast_pitch',
                    'offset_mast_swing', 'offset_mast_roll', *BASE_NAMES[:3])


def parameter_unit(name) -> str:
    """Return the unit of a parameter's value times 1000: 'mm', 'mrad' or '‰'."""
    if name in ANGLE_PARAMETERS or name.endswith(('.wx', '.wy', '.wz')):
        return 'mrad'
    return '‰' if name.startswith('scale_') or name.endswith('.scale') else 'mm'


def identifiability_lines(identifiability, stage_cv, warnings) -> list:
    """Return what the constant errors' identification found, and whether they were kept."""
    if identifiability is None:
        return []
    held = identifiability.unidentifiable
    lines = [f'constant errors: {identifiability.rank} of {identifiability.n_parameters} '
             f'combinations identified (condition number {identifiability.condition_number:.3g})'
             f'; {len(held)} held at nominal: ' + '; '.join(held)]
    chosen = stage_cv['chosen']
    rows = {row['candidate']: row for row in stage_cv['candidates']}

    def beyond(label):
        value = rows.get(label, {}).get('extrapolation_rmse')
        return '' if value is None else f', {value * MM:.3f} mm beyond the trained ranges'

    lines.append('constant errors ' + (
        f'kept ({chosen}): leave-one-pose-out CV RMSE {stage_cv["constant_errors"] * MM:.3f} '
        f'mm{beyond(chosen)}; rigid fit {stage_cv["rigid"] * MM:.3f} mm{beyond("rigid")}'
        if 'constant_errors' in stage_cv['kept'] else
        f'left out: the rigid fit won the gate (leave-one-pose-out CV RMSE '
        f'{stage_cv["rigid"] * MM:.3f} mm{beyond("rigid")}; the best other candidate '
        f'{stage_cv["constant_errors"] * MM:.3f} mm)'))
    if len(rows) > 1:
        lines.append('constant-error candidates (leave-one-pose-out CV RMSE, mm; beyond the '
                     f'trained ranges on {stage_cv["extrapolation_folds"]} folds): ' + ', '.join(
                         f'{label} {row["cv_rmse"] * MM:.3f}'
                         + ('' if row['extrapolation_rmse'] is None
                            else f' / {row["extrapolation_rmse"] * MM:.3f}')
                         + (' (vetoed)' if row['vetoed'] else '')
                         + (' <- chosen' if label == chosen else '')
                         for label, row in rows.items()))
    elif len(stage_cv.get('prior_cv', ())) > 1:   # a model file of version 2
        lines.append('constant errors by prior (leave-one-pose-out CV RMSE, mm): ' + ', '.join(
            f'{"none" if row["prior_std"] is None else format(row["prior_std"] * MM, "g")} '
            f'{row["cv_rmse"] * MM:.3f}' for row in stage_cv['prior_cv']))
    if warnings:
        lines.extend(f'warning: {text}' for text in identifiability.warnings)
    return lines


def scale_lines(model) -> list:
    """Return the identified reading scale of each prismatic joint, where the stage was kept."""
    arm = model.identified_arm_
    if model.stage_cv_ is None or 'constant_errors' not in model.stage_cv_['kept'] or \
            not len(arm.prismatic_joints):
        return []
    return ['reading scale identified (a joint moves scale x its reading): ' + ', '.join(
        f'{arm.joint_names[joint]} {scale:.5f} ({(scale - 1.0) * MM:+.2f} ‰)'
        for joint, scale in zip(arm.prismatic_joints, arm.reading_scales))]


def narrow_lines(model) -> list:
    """Return the sentence on the joints beyond whose trained range the errors fade."""
    joint_range = model.joint_range_
    names = [name for name, narrow in zip(model.kinematics.joint_names, joint_range.narrow)
             if narrow]
    if not names:
        return []
    return [f'the training poses barely move {", ".join(names)}: beyond their trained range '
            'the constant errors fade to the rigid fit']


def compliance_lines(model) -> list:
    """Return whether the joint compliance stage was kept, and by which CV errors."""
    gate = model.stage_cv_
    if gate.get('compliance') is None or 'constant_errors' not in gate['kept']:
        return []   # not asked for (--no-compliance), or no constant errors to sit on
    without = gate['compliance_without']
    if model.compliance_ is None:
        return ['joint compliance left out: it did not beat the constant errors in '
                f'pose-disjoint CV ({gate["compliance"] * MM:.3f} mm against '
                f'{without * MM:.3f} mm on the same folds)']
    return [f'joint compliance kept: pose-disjoint CV RMSE {gate["compliance"] * MM:.3f} mm '
            f'(constant errors {without * MM:.3f} mm on the same folds); '
            f'{len(model.compliance_.terms)} load terms']


def reading_lines(model) -> list:
    """Return whether the once-per-turn reading errors were kept, their candidates' figures."""
    gate = model.stage_cv_.get('readings')
    if gate is None:
        return []   # no constant errors to sit on, or no joint that moved enough
    rows = ', '.join(f'{row["candidate"]} {row["cv_rmse"] * MM:.3f}'
                     + ('' if row['extrapolation_rmse'] is None
                        else f' / {row["extrapolation_rmse"] * MM:.3f}')
                     + (' (vetoed)' if row['vetoed'] else '')
                     + (' <- chosen' if row['candidate'] == gate['chosen'] else '')
                     for row in gate['candidates'])
    terms = model.readings_
    head = 'once-per-turn reading errors left out' if terms is None else \
        'once-per-turn reading errors kept (a sin q + b cos q): ' + ', '.join(
            f'{model.kinematics.joint_names[joint]} {amplitude * MM:.2f} mrad'
            for joint, amplitude in zip(terms.joints, terms.amplitudes()))
    return [f'{head}; candidates (leave-one-pose-out CV RMSE, mm; beyond the trained '
            f'ranges): {rows}']


def residual_line(model) -> str:
    """Return the residual stage's line: what was kept, and what beyond the ranges ruled out."""
    beyond = model.residual_beyond_
    line = residual_kind(model)
    if beyond and beyond.get('vetoed'):
        line += ('; clearly worse than none beyond the trained ranges, so passed over: '
                 + ', '.join(f'{label} ({beyond[label] * MM:.3f} mm against '
                             f'{beyond["none"] * MM:.3f} mm)' for label in beyond['vetoed']))
    return line


def residual_kind(model) -> str:
    if model.gaussian_process_ is not None:
        return (f'residual stage: Gaussian process of the joints, kernel '
                f'{model.gaussian_process_.regressor.kernel_} (by {model.cv_folds}-fold CV, '
                'beside RELM; its sigma is in corrected_pose_cov)')
    correction = model.joint_correction_
    if correction is not None:
        return (f'residual stage: joint-space correction dq(q), {correction.n_knots} knots per '
                'joint' + (f', periodic features of period {correction.period * MM:.0f} mm on '
                           'the prismatic joints' if correction.period else '')
                + f', ridge {correction.alpha:g} (by {model.cv_folds}-fold CV, beside RELM)')
    return 'residual stage: ' + (
        'none (no RELM beat the geometric model in CV)' if model.relm_ is None else
        f'RELM {model.relm_.n_hidden} nodes, λ {model.relm_.alpha:g}, inputs '
        f'{model.relm_inputs_} (by {model.cv_folds}-fold CV)')
