# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration report: one HTML page with PNG figures, for a person to read.

``write_report(model, dataset, out_dir)`` evaluates ``model`` on ``dataset`` (held-out samples)
and writes ``index.html`` and its figures: how the model was chosen and fitted (the ``auto``
ranking, the residual stage, how many samples lie where its correction fades), the Table 4
metrics, per-axis errors before and after over the samples (Fig. 8 style), distance-error
histograms, the 3-D residual vectors, the GA convergence curves when the model has them
(Fig. 5 style), each joint's correction dq(q) against its reading when the residual stage
is one in the joints, the parameter table with units and standard deviations,
identifiability warnings and flagged outliers. Errors are in mm; parameters in mm, mrad or
per mille.
"""

import html
from pathlib import Path

from calib_ros.methods.contract import resolved
from calib_ros.methods.report_lines import parameter_unit
from calib_ros.methods.residual import ResidualStage
from calib_ros.metrics import AXES, evaluation, MM
from calib_ros.reporting.summary import fade_notes
from calib_ros.workflow.dataset import atomic_write_text
from matplotlib.figure import Figure
import numpy as np

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 60em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
td, th { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.warning { color: #a40; }
img { max-width: 100%; }
"""


def _save(figure, path) -> str:
    # Each figure sets its margins itself: tight_layout draws every figure twice (about 40 %
    # of the report's time), and the report is written beside the live path.
    figure.savefig(path)
    return path.name


def _axis_errors_figure(before, after, path):
    figure = Figure(figsize=(9, 6.5), dpi=100)
    figure.subplots_adjust(left=0.09, right=0.98, bottom=0.08, top=0.93, hspace=0.25)
    for index, axis_name in enumerate(AXES):
        axes = figure.add_subplot(3, 1, index + 1)
        axes.plot(before[:, index], 'o-', color='tab:red', markersize=3, label='before')
        axes.plot(after[:, index], 'o-', color='tab:green', markersize=3, label='after')
        axes.axhline(0.0, color='#888', linewidth=0.8)
        axes.set_ylabel(f'{axis_name} error (mm)')
        if index == 0:
            # Above the axes, beside the title: inside, it would hide samples.
            axes.set_title('Errors per axis over the samples (Fig. 8 style)', loc='left')
            axes.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=2, frameon=False)
    axes.set_xlabel('sample')
    return _save(figure, path)


def _histogram_figure(before, after, path):
    figure = Figure(figsize=(9, 3.5), dpi=100)
    figure.subplots_adjust(left=0.08, right=0.98, bottom=0.15, top=0.9, wspace=0.22)
    for index, (label, values, colour) in enumerate((('before', before, 'tab:red'),
                                                     ('after', after, 'tab:green'))):
        axes = figure.add_subplot(1, 2, index + 1)
        axes.hist(values, 30, color=colour)
        axes.set_title(f'distance error {label}: mean {values.mean():.2f} mm')
        axes.set_xlabel('distance error (mm)')
        axes.set_ylabel('samples')
    return _save(figure, path)


def _vectors_figure(points, errors_mm, path):
    figure = Figure(figsize=(7, 6), dpi=100)
    figure.subplots_adjust(left=0.02, right=0.95, bottom=0.03, top=0.95)
    axes = figure.add_subplot(projection='3d')
    length = np.linalg.norm(errors_mm, axis=1)
    # Arrows magnified so the longest is a tenth of the point cloud's extent (m per mm).
    extent = float(np.max(np.ptp(points, axis=0))) or 1.0
    scale = 0.1 * extent / max(float(length.max()), 1e-12)
    axes.quiver(*points.T, *(errors_mm * scale).T, color='tab:blue', linewidth=0.8)
    axes.scatter(*points.T, s=4, color='#444')
    axes.set_xlabel('x (m)')
    axes.set_ylabel('y (m)')
    axes.set_zlabel('z (m)')
    axes.set_title(f'Residual vectors after calibration (longest {length.max():.2f} mm, '
                   f'drawn {scale * MM:.0f}x)')
    return _save(figure, path)


def _convergence_figure(history, path):
    figure = Figure(figsize=(7, 3.5), dpi=100)
    figure.subplots_adjust(left=0.12, right=0.97, bottom=0.15, top=0.9)
    axes = figure.add_subplot()
    for key, label in (('global_optimal', 'best so far'), ('optimal', 'generation best'),
                       ('average', 'generation mean')):
        if key in history:
            axes.plot(np.asarray(history[key]) * MM, label=label)   # stored in m
    axes.set_xlabel('generation')
    axes.set_ylabel('J = limit - RMSE (mm)')
    axes.set_title('GA convergence (Fig. 5 style)')
    axes.legend()
    return _save(figure, path)


def _joint_correction_figure(correction, robot, path):
    """Plot each joint's correction dq_j against its reading, the training readings marked."""
    n_joints = len(robot.joint_names)
    columns = 3 if n_joints > 4 else n_joints
    rows = -(-n_joints // columns)
    figure = Figure(figsize=(3.2 * columns, 2.6 * rows), dpi=100)
    # Margins in inches, so that they hold for any number of joints.
    width, height = figure.get_size_inches()
    figure.subplots_adjust(left=0.65 / width, right=1 - 0.15 / width, bottom=0.55 / height,
                           top=1 - 0.45 / height, wspace=0.45, hspace=0.55)
    readings = np.linspace(correction.low, correction.high, 200)
    delta = correction.delta(readings) * MM
    for index, (name, kind) in enumerate(zip(robot.joint_names, robot.joint_types)):
        axes = figure.add_subplot(rows, columns, index + 1)
        axes.plot(readings[:, index], delta[:, index], color='tab:blue')
        trained = correction.readings[:, index]
        axes.plot(trained, np.zeros_like(trained), '|', color='#444', markersize=8,
                  label='training readings')
        unit = 'mm' if kind == 'prismatic' else 'mrad'
        axes.set_xlabel(f'{name} reading ({"m" if kind == "prismatic" else "rad"})')
        axes.set_ylabel(f'dq ({unit})')
        if index == 0:
            axes.legend(loc='best', fontsize='small', frameon=False)
    figure.suptitle('Joint-space correction dq(q) the calibration found (q + dq into the '
                    'kinematics)')
    return _save(figure, path)


def _table(headers, rows) -> str:
    head = ''.join(f'<th>{html.escape(str(h))}</th>' for h in headers)
    body = ''.join('<tr>' + ''.join(
        f'<td>{value:.2f}</td>' if isinstance(value, float) else
        f'<td>{html.escape(str(value))}</td>' for value in row) + '</tr>' for row in rows)
    return f'<table><tr>{head}</tr>{body}</table>'


def _parameter_section(state) -> tuple:
    """Return (HTML of the parameter table, warnings, outlier rows) of a model's state."""
    parameters = state.get('parameters')
    warnings = list(state.get('identifiability', {}).get('warnings', []))
    outliers = state.get('outliers', {}).get('rows', [])
    if not parameters:
        return '<p>This method models error parameters per pose (no global parameter table).' \
               '</p>', warnings, outliers
    names, design = parameters['names'], parameters['design']
    identified = parameters['identified']
    if 'fitted' in parameters:
        std = dict(zip(parameters['fitted'], parameters['std']))
        fitted = set(std)
    else:   # a GA gives no standard deviations
        std, fitted = {}, set(state['settings']['identified'])

    def spread(name):
        if name not in fitted:
            return 'held'
        return f'{std[name] * MM:.2f}' if name in std else 'not estimated'

    rows = [[name, parameter_unit(name), value * MM, (value - nominal) * MM, spread(name)]
            for name, nominal, value in zip(names, design, identified)]
    return (_table(['parameter', 'unit', 'identified', 'change', 'std (1 sigma)'], rows),
            warnings, outliers)


def write_report(model, dataset, out_dir, title='Calibration report') -> Path:
    """Write ``out_dir/index.html`` and its figures; return the page's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    before = dataset.positions - model.predict_nominal(dataset.joints)
    after = dataset.positions - model.predict(dataset.joints)
    metrics = evaluation(before, after)   # what evaluate_model gives, from these predictions
    before, after = before * MM, after * MM
    figures = [_axis_errors_figure(before, after, out / 'axis_errors.png'),
               _histogram_figure(np.linalg.norm(before, axis=1), np.linalg.norm(after, axis=1),
                                 out / 'distance_histograms.png'),
               _vectors_figure(dataset.positions, after, out / 'residual_vectors.png')]
    state = model.to_dict()
    history = state.get('elga', {}).get('history')
    if history:
        figures.append(_convergence_figure(history, out / 'convergence.png'))
    chosen = resolved(model)
    correction = chosen.joint_correction_ if isinstance(chosen, ResidualStage) else None
    if correction is not None:
        figures.append(_joint_correction_figure(correction, model.kinematics,
                                                out / 'joint_correction.png'))
    metric_rows = []
    for label, key in (('before (nominal)', 'before'), ('after (calibrated)', 'after')):
        m = metrics[key]
        metric_rows.append([label, *m['rmse'], *m['mae'], *m['maxe'], m['distance']['mean'],
                            m['distance']['max']])
    headers = ['', *(f'{metric} {axis}' for metric in ('RMSE', 'MAE', 'MAXE') for axis in AXES),
               'distance mean', 'distance max']
    parameters, warnings, outliers = _parameter_section(state)
    notes = model.summary_lines(warnings=False) + fade_notes(model, dataset.joints)
    notes_html = ''.join(f'<li>{html.escape(text)}</li>' for text in notes)
    # Only the least-squares methods analyse identifiability and flag outliers.
    analysed = 'identifiability' in state
    warning_html = (''.join(f'<li class="warning">{html.escape(text)}</li>' for text in warnings)
                    if warnings else '<p>No identifiability warnings.</p>' if analysed else
                    f'<p>Not analysed by {html.escape(model.method)}; the least-squares '
                    'methods (lm, lm-relm, elga-lm-relm) analyse it.</p>')
    outlier_html = (f'<p>{len(outliers)} training samples flagged as outliers (rows '
                    f'{html.escape(str(outliers))}).</p>' if outliers else
                    '<p>No training sample was flagged as an outlier.</p>' if analysed else
                    f'<p>Not checked by {html.escape(model.method)}.</p>')
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{STYLE}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Method <b>{html.escape(model.method)}</b> for <b>{html.escape(model.kinematics.name)}</b>,
evaluated on {metrics['n']} samples. All errors in mm.</p>
<ul>{notes_html}</ul>
<h2>Errors (Table 4)</h2>
{_table(headers, metric_rows)}
<h2>Figures</h2>
{''.join(f'<p><img src="{name}" alt="{name}"></p>' for name in figures)}
<h2>Parameters</h2>
{parameters}
<h2>Identifiability</h2>
{f'<ul>{warning_html}</ul>' if warnings else warning_html}
<h2>Outliers</h2>
{outlier_html}
</body></html>
"""
    path = out / 'index.html'
    atomic_write_text(path, page)
    return path
