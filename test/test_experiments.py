# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The paper's experiments on the twin reproduce its qualitative findings (few repeats)."""

from calib_ros.sim.paper import elga_relm as experiments
import numpy as np
import pytest


def test_table4_reports_every_row_and_reads_against_the_floor():
    result = experiments.table4()
    rows = result['rows']
    assert result['split'] == 'sample'   # the twin's default (the CLI test asks for 'pose')
    methods_b = ['adjoint-ridge', 'adjoint-lasso', 'adjoint-elasticnet']
    assert set(rows) == {'before', 'elga', 'elga-relm', 'floor', 'lm', 'lm-relm', *methods_b}
    totals = [rows[k]['rmse_total'] for k in ('before', 'elga', 'elga-relm')]
    assert totals == sorted(totals, reverse=True), totals
    # Near the floor, not far below it (a leak would be): on this sample split a RELM of the
    # readings learns the mean backlash of the usual approach to a pose, which the floor holds.
    assert rows['elga-relm']['rmse_total'] > 0.8 * rows['floor']['rmse_total']
    assert min(result['reduction_pct']['rmse']) >= 78.0
    # Method B on the same split: better than ELGA-RELM, within 1.2x of the floor.
    for name in methods_b:
        assert rows[name]['rmse_total'] < rows['elga-relm']['rmse_total']
        assert rows[name]['rmse_total'] < 1.2 * rows['floor']['rmse_total']


def test_table3_regularization_prevents_overfitting():
    result = experiments.table3(repeats=5, nodes=(50, 300))
    by_nodes = {row['nodes']: row for row in result['rows']}
    assert by_nodes[300]['no_regularization'] >= 4
    assert all(row['regularization'] == 0 for row in result['rows'])


def test_table5_relm_generalizes_better_than_elm_and_fits_faster_than_bp():
    result = experiments.table5(repeats=1, nodes=(180,))
    row = result['rows'][0]
    assert row['RELM']['test_rmse'] < row['ELM']['test_rmse']
    assert row['RELM']['fit_s'] < row['BP']['fit_s']


def test_figure7_and_table2_shapes():
    figure = experiments.figure7(repeats=2, nodes=(10, 140))
    assert [row['nodes'] for row in figure['rows']] == [10, 140]
    assert all(np.isfinite(row['rms_maxe']) and row['rms_maxe'] > 0 for row in figure['rows'])
    table = experiments.table2(repeats=2)
    labels = [row['activation'] for row in table['rows']]
    assert labels == ['Gaussian (0,1)', 'Gaussian (2,1)', 'Radial basis', 'Tanh', 'Sigmoid']
    assert all(len(row['train_rmse_axes']) == 3 for row in table['rows'])


def test_figure5_elitism_and_elga_improve_on_the_plain_ga():
    result = experiments.figure5(repeats=6)
    rows = {(row['variant'], row['pop_size']): row for row in result['rows']}
    plain = rows[('GA, no elitism', 30)]
    elga = rows[('ELGA', 30)]
    assert elga['final_fitness_mean'] > plain['final_fitness_mean']
    assert rows[('ELGA', 1000)]['final_fitness_mean'] >= elga['final_fitness_mean']
    curve = elga['median_run']['optimal']
    assert curve == sorted(curve)
    assert len(curve) == 50


def test_table6_compensated_iii_trajectory_is_within_10_mm():
    result = experiments.table6()
    rows = result['rows']
    assert result['n_targets'] == 100
    assert max(rows['nominal']['maxe']) > 50.0
    for name in ('elga-relm', 'lm-relm'):
        assert max(rows[name]['maxe']) < 10.0


def test_iii_trajectory_and_the_solver_reach_their_targets():
    from calib_ros.workflow.compensation import iii_trajectory, solve_trajectory
    from calib_ros.errors import CalibrationError
    from calib_ros.kinematics.roof_bolter import JOINT_LIMITS, RoofBolterKinematics
    kinematics = RoofBolterKinematics()
    start = JOINT_LIMITS.mean(axis=1) * 0.5
    centre = kinematics.position(start[None])[0]
    targets = iii_trajectory(centre)
    assert targets.shape == (100, 3)
    # Three columns 0.5 m apart in y, each a 0.6 m stroke in z.
    assert sorted(set(np.round(targets[:, 1] - centre[1], 6))) == [-0.5, 0.0, 0.5]
    assert np.isclose(np.ptp(targets[:34, 2]), 0.6)
    commands = solve_trajectory(kinematics.position, targets, start, JOINT_LIMITS)
    assert np.all((commands >= JOINT_LIMITS[:, 0]) & (commands <= JOINT_LIMITS[:, 1]))
    assert np.max(np.linalg.norm(kinematics.position(commands) - targets, axis=1)) < 1e-4
    with pytest.raises(CalibrationError, match='not reached within the joint limits'):
        solve_trajectory(kinematics.position, [[30.0, 0.0, 0.0]], start, JOINT_LIMITS)


def test_the_residual_stage_never_makes_lm_worse_on_unseen_poses():
    from calib_ros.sim.twin_config import NONGEOMETRIC_CONFIG, TwinConfig
    result = experiments.residual_value(
        {'default': TwinConfig(),
         'non-geometric': TwinConfig.from_yaml(NONGEOMETRIC_CONFIG)},
        seeds=(1,), methods=('lm', 'lm-relm'))
    rows = {row['twin']: row for row in result['rows']}
    for row in rows.values():
        assert row['lm-relm'] <= row['lm']
    # The non-geometric errors are real: LM alone does worse on that twin, same seed.
    assert rows['non-geometric']['lm'] > rows['default']['lm']
