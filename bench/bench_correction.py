# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's work per joint state, for each method: against ELGA-RELM in the same run.

For every joint state the calibrator computes the nominal pose, the corrected position and
its covariance (``calibrator/corrected_pose_cov``): for a least-squares model the parameter
covariance carried through the Jacobian at that joint state, for the others a constant.
This bench times those calls one joint state at a time, as the node makes them, on models
fitted to the twin's 300 training samples, and prints each method's cost against
ELGA-RELM's and against the 5 ms between joint states at 200 Hz.

    python bench/bench_correction.py [--calls N]
"""

import argparse
import json
from pathlib import Path
import statistics
import time

from calib_ros.methods.contract import HasPositionCovariance
from calib_ros.methods.registry import make_method
from common import markdown_table, paper_problem, run_record
import numpy as np
from threadpoolctl import threadpool_limits

METHODS = ('elga-relm', 'lm', 'lm-relm', 'adjoint-ridge')
JOINT_STATE_PERIOD_S = 1.0 / 200.0


def per_call_seconds(function, joints) -> float:
    """Return the median time of ``function`` over single joint states (after a warm-up)."""
    function(joints[:1])
    times = []
    for row in joints:
        start = time.perf_counter()
        function(row[None])
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    costs = results['per_joint_state_us']
    rows = [['nominal pose (every method)', '', '', f'{results["nominal_us"]:.1f}', '', '']]
    rows += [[name, f'{cost["predict"]:.1f}', f'{cost["covariance"]:.1f}', f'{cost["total"]:.1f}',
              f'{cost["total"] / costs["elga-relm"]["total"]:.2f}x',
              f'{100 * cost["total"] * 1e-6 / JOINT_STATE_PERIOD_S:.1f} %']
             for name, cost in costs.items()]
    headers = ['method', 'predict', 'covariance', 'with the nominal pose', 'x ELGA-RELM',
               'of 5 ms']
    return (f'Per joint state, median of {results["calls"]} single calls (1 BLAS thread), '
            'µs:\n\n' + markdown_table(headers, rows))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--calls', type=int, default=2000, help='joint states per method')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    twin, experiment, _ = paper_problem()
    train = experiment.train
    rng = np.random.default_rng(0)
    joints = experiment.test.readings[rng.integers(0, len(experiment.test.readings),
                                                   args.calls)]
    print(f'per joint state, median of {args.calls} single calls (1 BLAS thread), in µs')
    nominal = per_call_seconds(twin.kinematics.transform, joints)
    print(f'  {"nominal pose (every method)":30s} {nominal * 1e6:8.1f}')
    costs, parts = {}, {}
    with threadpool_limits(1):
        for name in METHODS:
            model = make_method(name, seed=0).fit(train.readings, train.measured)
            predict = per_call_seconds(model.predict, joints)
            covariance = (per_call_seconds(model.position_covariance, joints)
                          if isinstance(model, HasPositionCovariance) else 0.0)
            costs[name] = nominal + predict + covariance
            parts[name] = {'predict': predict * 1e6, 'covariance': covariance * 1e6,
                           'total': costs[name] * 1e6}
            print(f'  {name:13s} predict {predict * 1e6:8.1f}, covariance '
                  f'{covariance * 1e6:8.1f}; with the nominal pose {costs[name] * 1e6:8.1f} '
                  f'({costs[name] / costs["elga-relm"]:.2f}x ELGA-RELM, '
                  f'{100 * costs[name] / JOINT_STATE_PERIOD_S:.1f} % of 5 ms)')
    if args.json:
        results = run_record(calls=args.calls, nominal_us=nominal * 1e6,
                             per_joint_state_us=parts)
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')


if __name__ == '__main__':
    main()
