# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
RELM speed and accuracy: ours against scikit-learn's MLPRegressor (the paper's BP), same run.

Target (issue 2): RELM fit with L = 140 on N = 300 <= 2 ms and >= 100x faster than
MLPRegressor at no worse test RMSE.

    python bench/bench_relm.py [--repeats N]
"""

import argparse
import json
from pathlib import Path
import warnings

from calib_ros.methods.relm import RELMRegressor
from calib_ros.metrics import rmse_total
from common import markdown_table, median_seconds, residual_problem, run_record
import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits


def _sixfold_lambda(seed):
    """RELM whose λ is chosen by sixfold cross-validation, as the paper chose its λ = 1."""
    return GridSearchCV(RELMRegressor(140, random_state=seed),
                        {'alpha': [0.01, 0.03, 0.1, 0.3, 1.0, 3.0]},
                        cv=KFold(6, shuffle=True, random_state=seed),
                        scoring='neg_mean_squared_error')


def _bp(seed):
    return make_pipeline(StandardScaler(), MLPRegressor(
        hidden_layer_sizes=(140,), activation='logistic', solver='lbfgs', max_iter=2000,
        random_state=seed))


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    fits = results['fit_ms']
    best = min(fits['RELM, default BLAS threads'], fits['RELM, 1 BLAS thread'])
    text = (f'Fits of L = 140 on {results["n_samples"]} samples, median of {results["repeats"]} '
            f'(MLPRegressor: {results["mlp_seeds"]}); MLPRegressor / RELM '
            f'{fits["MLPRegressor"] / best:,.0f}x (target >= 100x):\n\n'
            + markdown_table(['fit', 'ms'], [[name, f'{ms:.3f}'] for name, ms in fits.items()]))
    rmse = results['test_rmse_mm']
    return text + (f'\nTest RMSE, mean over {results["twins"]} twins, mm:\n\n'
                   + markdown_table(['', 'mm', 'x MLPRegressor'],
                                    [[name, f'{value:.2f}', f'{value / rmse["MLPRegressor"]:.3f}']
                                     for name, value in rmse.items()]))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=200)
    parser.add_argument('--twins', type=int, default=3, help='twin seeds for the accuracy')
    parser.add_argument('--mlp-seeds', type=int, default=3,
                        help='MLPRegressor fits timed, and seeds per twin for its accuracy')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    x_train, e_train, _, _ = residual_problem()
    relm = RELMRegressor(n_hidden=140, alpha=1.0, random_state=0)
    print(f'RELM benchmark: L = 140, N = {len(x_train)}, median of {args.repeats} fits')
    relm_default = median_seconds(lambda: relm.fit(x_train, e_train), args.repeats)
    with threadpool_limits(1):
        relm_single = median_seconds(lambda: relm.fit(x_train, e_train), args.repeats)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', ConvergenceWarning)
        bp_seconds = median_seconds(lambda: _bp(0).fit(x_train, e_train * 1e3), args.mlp_seeds)
        # Both learners draw random weights: compare means over seeds and over twins.
        relm_rmse, tuned_rmse, bp_rmse, baseline = [], [], [], []
        for twin_seed in range(args.twins):
            x_train, e_train, x_test, e_test = residual_problem(twin_seed)
            baseline.append(rmse_total(e_test) * 1e3)
            relm_rmse += [rmse_total(e_test - RELMRegressor(140, random_state=s).fit(
                x_train, e_train).predict(x_test)) * 1e3 for s in range(5)]
            tuned_rmse += [rmse_total(e_test - _sixfold_lambda(s).fit(
                x_train, e_train).predict(x_test)) * 1e3 for s in range(5)]
            bp_rmse += [rmse_total(e_test * 1e3 - _bp(s).fit(x_train, e_train * 1e3).predict(
                x_test)) for s in range(args.mlp_seeds)]
    best = min(relm_default, relm_single)
    print(f'  RELM fit (default BLAS threads)  {relm_default * 1e3:8.3f} ms')
    print(f'  RELM fit (1 BLAS thread)         {relm_single * 1e3:8.3f} ms  target <= 2 ms: '
          f'{"met" if best <= 0.002 else "MISSED"}')
    print(f'  MLPRegressor fit                 {bp_seconds * 1e3:8.1f} ms')
    ratio = bp_seconds / best
    print(f'  MLPRegressor / RELM: {ratio:,.0f}x  target >= 100x: '
          f'{"met" if ratio >= 100 else "MISSED"}')
    relm_mean, tuned_mean, bp_mean = np.mean(relm_rmse), np.mean(tuned_rmse), np.mean(bp_rmse)
    print(f'  test RMSE, mean over {args.twins} twins (RELM 5 seeds, MLP {args.mlp_seeds} seeds '
          'each):')
    print(f'    ELGA alone {np.mean(baseline):.2f} mm; MLPRegressor {bp_mean:.2f} mm')
    for label, value in (('RELM, λ = 1 (default)', relm_mean),
                         ('RELM, λ by sixfold CV (the paper)', tuned_mean)):
        print(f'    {label:34s} {value:.2f} mm  ({value / bp_mean:.3f}x MLP; no worse: '
              f'{"yes" if value <= bp_mean else "NO"})')
    if args.json:
        results = run_record(
            repeats=args.repeats, twins=args.twins, mlp_seeds=args.mlp_seeds,
            n_samples=len(x_train),
            fit_ms={'RELM, default BLAS threads': relm_default * 1e3,
                    'RELM, 1 BLAS thread': relm_single * 1e3, 'MLPRegressor': bp_seconds * 1e3},
            test_rmse_mm={'ELGA alone': float(np.mean(baseline)), 'MLPRegressor': float(bp_mean),
                          'RELM, λ = 1 (default)': float(relm_mean),
                          'RELM, λ by sixfold CV (the paper)': float(tuned_mean)})
        args.json.write_text(json.dumps(results, indent=1, ensure_ascii=False) + '\n',
                             encoding='utf-8')


if __name__ == '__main__':
    main()
