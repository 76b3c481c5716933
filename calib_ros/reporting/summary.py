# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""What a fitted model says of itself, in words: for the CLI's output and the HTML report."""

from calib_ros.methods.contract import ChoosesCandidate, FlagsOutliers, HasResidualStage, resolved
from calib_ros.methods.healed import HealedModel
from calib_ros.methods.identifiability import error_names
from calib_ros.methods.lm import BASE_NAMES
from calib_ros.methods.roof_bolter_lm import LMCalibration
from calib_ros.methods.serial_lm import SerialLMCalibration
from calib_ros.metrics import MM
import numpy as np

#: The parameters that are angles (the rest are lengths, and the extension scale); their
#: SI values times 1000 are mrad (angles), mm (lengths) and per mille (the scale).
ANGLE_PARAMETERS = ('offset_boom_swing', 'offset_boom_lift', 'offset_mast_pitch',
                    'offset_mast_swing', 'offset_mast_roll', *BASE_NAMES[:3])


def parameter_unit(name) -> str:
    """Return the unit of a parameter's value times 1000: 'mm', 'mrad' or '‰'."""
    if name in ANGLE_PARAMETERS or name.endswith(('.wx', '.wy', '.wz')):
        return 'mrad'
    return '‰' if name.startswith('scale_') else 'mm'


def faded_count(model, joints) -> int:
    """
    Return how many of ``joints`` get less than the full residual correction.

    Zero for a model without a residual stage, and for ELGA-RELM, whose RELM (as the
    paper's) does not fade.
    """
    chosen = resolved(model)
    if not isinstance(chosen, HasResidualStage) or not chosen.has_residual():
        return 0
    return int(np.count_nonzero(chosen.residual_weight(joints) < 1.0))


def fade_notes(model, joints) -> list:
    """Return the sentence on how many of ``joints`` the residual correction fades at, if any."""
    faded = faded_count(model, joints)
    if not faded:
        return []
    return [f'{faded} of {len(joints)} samples lie outside the range the training poses '
            'covered: there the residual correction fades out (geometric model only)']


def outlier_rows(model) -> np.ndarray:
    """Return the training rows a least-squares fit flagged (none for other methods)."""
    chosen = resolved(model)
    return np.asarray(chosen.outliers_ if isinstance(chosen, FlagsOutliers) else (), dtype=int)


def _ranking_entry(row) -> str:
    """Return one candidate of an ``auto`` ranking as text: its CV RMSE and why it stopped."""
    cv = row['cv_rmse'] if row['cv_rmse'] is not None else row.get('cv_rmse_partial')
    figure = f'{cv * MM:.3f} mm on {row["folds"]} folds' if cv is not None else 'no CV'
    if row.get('extrapolation_rmse') is not None:
        figure += f', {row["extrapolation_rmse"] * MM:.3f} mm beyond the trained ranges'
    return f'  {row["method"]}: {figure}; {row["stopped"]}'


def model_summary(model, warnings=True) -> list:
    """Return lines on how ``model`` was chosen and fitted; ``warnings``: identifiability too."""
    lines = []
    if isinstance(model, HealedModel):
        change = model.change.describe(model.kinematics, model.delta, model.sigma)
        return [f'healed: {change}, on the {model.inner.method} model below',
                *model_summary(model.inner, warnings)]
    if isinstance(model, ChoosesCandidate):
        lines.append('auto: pose-disjoint CV RMSE of each method, best first (and beyond the '
                     'trained ranges, range-disjoint CV, where judged):')
        lines.extend(_ranking_entry(row) for row in model.ranking_)
        lines.append(f'auto: chosen {model.chosen_label_}')
        if model.note_:
            lines.append(f'auto: {model.note_}')
    model = resolved(model)
    if isinstance(model, LMCalibration):
        lines.extend(_least_squares_summary(model, warnings))
    elif isinstance(model, SerialLMCalibration):
        lines.extend(_serial_least_squares_summary(model, warnings))
    elif model.method.startswith('adjoint-'):
        lines.append(_adjoint_summary(model))
        lines.extend(_identifiability_lines(model.identifiability_, model.stage_cv_, warnings))
        lines.extend(_narrow_lines(model))
    elif model.method == 'rigid':
        lines.append(f'rigid: base and target fit RMS {model.base_tool_rms_ * MM:.3f} mm, target '
                     f'offset {np.round(model.tool_ * MM, 2).tolist()} mm; the arm at nominal')
    else:
        names = model.kinematics.parameter_names
        delta = (model.params_ - model.kinematics.design_parameters) * MM
        lines.append(f'ELGA training RMSE {model.elga_result_.fun * MM:.2f} mm; identified '
                     'corrections (mm): ' + ', '.join(
                         f'Δ{name} {value:+.0f}' for name, value in zip(names, delta)
                         if name in model.identified))
        gate = model.stage_cv_
        if gate is not None:
            lines.append('stages kept by pose-disjoint CV: ' + ' -> '.join(gate['kept']) + ' ('
                         + ', '.join(f'{name} {gate[name] * MM:.2f} mm' for name in
                                     ('nominal', 'elga', 'relm') if name in gate) + ')')
            beyond = gate['extrapolation']
            if beyond:
                lines.append('beyond the trained ranges (range-disjoint CV RMSE, mm): '
                             + ', '.join(f'{label} {value * MM:.2f}'
                                         + (' (vetoed)' * (label in gate['vetoed']))
                                         for label, value in beyond.items()))
    return lines


def _least_squares_summary(model, warnings) -> list:
    result = model.result_
    std = dict(zip(result['identified'], np.asarray(result['std']) * MM))
    lines = [f'{model.method}: LM training RMSE {result["rmse"] * MM:.2f} mm; '
             + ', '.join(f'{name} ±{value:.2f} {parameter_unit(name)}'
                         for name, value in std.items()) + ' (1 sigma)']
    if warnings:
        lines.extend(f'warning: {text}' for text in result['identifiability'].warnings)
    gate = model.stage_cv_
    beyond = '' if gate is None or gate['extrapolation'] is None else (
        f'; beyond the trained ranges {gate["extrapolation"]["least_squares"] * MM:.3f} mm '
        f'against {gate["extrapolation"]["rigid"] * MM:.3f} mm')
    if gate is not None and 'least_squares' not in gate['kept']:
        why = gate['vetoed'] or 'it did not beat the rigid fit in pose-disjoint CV'
        lines.append(f'least squares left out: {why} ({gate["least_squares"] * MM:.3f} mm '
                     f'against {gate["rigid"] * MM:.3f} mm{beyond})')
    elif gate is not None:
        lines.append(f'least squares kept: pose-disjoint CV RMSE {gate["least_squares"] * MM:.3f}'
                     f' mm against the rigid fit\'s {gate["rigid"] * MM:.3f} mm{beyond}')
    lines.append(_residual_line(model))
    return lines


def _identifiability_lines(identifiability, stage_cv, warnings) -> list:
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


def _narrow_lines(model) -> list:
    """Return the sentence on the joints beyond whose trained range the errors fade."""
    joint_range = model.joint_range_
    names = [name for name, narrow in zip(model.arm.joint_names, joint_range.narrow) if narrow]
    if not names:
        return []
    return [f'the training poses barely move {", ".join(names)}: beyond their trained range '
            'the constant errors fade to the rigid fit']


def _serial_least_squares_summary(model, warnings) -> list:
    fit = model.constant_fit_
    free = [i for i, name in enumerate(error_names(model.arm)) if name not in model.fixed]
    largest = sorted(free, key=lambda i: -fit.std[i])[:3]
    names = error_names(model.arm)
    lines = [f'{model.method}: training RMSE {fit.rmse * MM:.3f} mm (rigid fit '
             f'{fit.rmse_start * MM:.3f} mm), noise {fit.noise_std * MM:.3f} mm per coordinate; '
             'largest sigmas ' + ', '.join(
                 f'{names[i]} ±{fit.std[i] * MM:.2f} {parameter_unit(names[i])}'
                 for i in largest)]
    lines.extend(_identifiability_lines(fit.subspace.identifiability, model.stage_cv_,
                                        warnings))
    lines.extend(_compliance_lines(model))
    lines.extend(_narrow_lines(model))
    if model.residual:
        lines.append(_residual_line(model))
    return lines


def _compliance_lines(model) -> list:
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


def _residual_line(model) -> str:
    """Return the residual stage's line: what was kept, and what beyond the ranges ruled out."""
    beyond = model.residual_beyond_
    line = _residual_kind(model)
    if beyond and beyond.get('vetoed'):
        line += ('; clearly worse than none beyond the trained ranges, so passed over: '
                 + ', '.join(f'{label} ({beyond[label] * MM:.3f} mm against '
                             f'{beyond["none"] * MM:.3f} mm)' for label in beyond['vetoed']))
    return line


def _residual_kind(model) -> str:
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


def _adjoint_summary(model) -> str:
    modelled = sum(regressor is not None for regressor in model.regressors_)
    r2 = [value for value in model.r2_ if value is not None]
    cv = model.regression_cv_
    if cv['with'] is None:
        verdict = f'left out: {cv.get("note", "no out-of-fold CV")}'
    elif cv['kept']:
        verdict = (f'kept: out-of-fold pose-disjoint CV RMSE {cv["with"] * MM:.3f} mm with '
                   f'them, {cv["without"] * MM:.3f} mm without, on the same folds')
    else:
        verdict = (f'left out: they were not clearly better in out-of-fold pose-disjoint CV '
                   f'({cv["with"] * MM:.3f} mm with, {cv["without"] * MM:.3f} mm without, '
                   'on the same folds)')
    inputs = model.inputs_ + (' (by pose-disjoint CV: ' + ', '.join(
        f'{row["inputs"]} {row["cv_rmse"] * MM:.3f} mm' for row in model.input_cv_) + ')'
        if len(model.input_cv_) > 1 else '')
    return (f'base+target fit RMS {model.base_tool_rms_ * MM:.3f} mm, target offset '
            f'{np.round(model.tool_ * MM, 2).tolist()} mm; {modelled} error parameters '
            f'modelled on {inputs} (regressions {verdict}), training R^2 median '
            f'{np.median(r2) if r2 else float("nan"):.2f}'
            + (f'; {model.unconverged_fits_} CV fits stopped at the iteration limit'
               if model.unconverged_fits_ else ''))
