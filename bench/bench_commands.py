# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The machine's commands during a recalibration: target -> compensated command latency.

The calibrator executable runs on a stored campaign of the roof-bolter twin (``--poses``
dwells and the model fitted on them, test/ros_harness.stored_campaign); this bench's own
node sends targets to ``calibrator/target`` at ``--rate`` and times each compensated
command, first at rest for ``--rest`` s, then during a ``--method`` recalibration. The
baseline is the same stream at rest, in the same run. Targets (issue 41): every target
answered; p99 during the solve <= 2x the p99 at rest + 20 ms; no gap between commands over
0.25 s. ``--json FILE`` writes the figures with the commit, the date and the machine.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import time

from calib_ros.ros.framework.discovery import localhost_environment
from common import markdown_table, Processes, ROOT, run_record
import numpy as np

sys.path.insert(0, str(ROOT / 'test'))
from ros_harness import Graph, stored_campaign, TargetStream  # noqa: E402, I100 (test/ above)


def stream_figures(targets, start, end) -> dict:
    """Return the latencies (ms) and the longest gap of the targets sent between two times."""
    stamps = targets.between(start, end)
    latency = targets.latencies_s(stamps) * 1e3
    return {'sent': len(stamps), 'answered': int(latency.size),
            'p50_ms': float(np.percentile(latency, 50)) if latency.size else None,
            'p99_ms': float(np.percentile(latency, 99)) if latency.size else None,
            'max_ms': float(latency.max()) if latency.size else None,
            'longest_gap_s': targets.longest_gap_s(start, end)}


def run(args) -> dict:
    """Start the calibrator, stream the targets at rest and during a solve; return figures."""
    import rclpy
    from std_srvs.srv import Trigger
    with tempfile.TemporaryDirectory() as directory:
        data_dir = Path(directory) / 'data'
        twin = stored_campaign(data_dir, poses=args.poses)
        rclpy.init()
        graph, processes = Graph(), Processes(directory)
        try:
            processes('calibrator', data_dir=data_dir, method=args.method, seed=0,
                      plan_learning_curve=False, max_stamp_future_s=0.5)
            targets = TargetStream(graph, twin, rate_hz=args.rate)
            if not graph.spin_until(lambda: len(targets.answered) >= 5, 120.0):
                raise RuntimeError('no compensated command came')
            rest_start = time.monotonic()
            graph.spin_until(lambda: time.monotonic() > rest_start + args.rest, args.rest + 1)
            rest_end = time.monotonic()
            client = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
            client.wait_for_service(timeout_sec=60.0)
            asked = time.monotonic()
            solve = client.call_async(Trigger.Request())
            if not graph.spin_until(solve.done, 600.0):
                raise RuntimeError('calibrator/recalibrate did not answer')
            answered = time.monotonic()
            targets.sending = False
            graph.spin_until(lambda: not targets.unanswered(), 10.0)
            answer = solve.result()
        finally:
            processes.stop()
            graph.close()
            rclpy.shutdown()
    rest = stream_figures(targets, rest_start, rest_end)
    during = stream_figures(targets, asked, answered)
    return {'method': args.method, 'poses': args.poses, 'rate_hz': args.rate,
            'solve_s': answered - asked, 'answer': answer.message[:200],
            'unanswered': len(targets.unanswered()), 'at_rest': rest, 'during_solve': during}


def _ms(value) -> str:
    """Return a latency (ms) as the tables print it; '-' where no target was answered."""
    return '-' if value is None else f'{value:.1f}'


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    rest, during = results['at_rest'], results['during_solve']
    rows = [[label, part['answered'], part['sent'], _ms(part['p50_ms']), _ms(part['p99_ms']),
             _ms(part['max_ms']), f'{part["longest_gap_s"]:.3f}']
            for label, part in (('at rest', rest), ('during the solve', during))]
    # A solve shorter than the targets' period may see none: then there is no ratio to give.
    ratio = 'no target answered during the solve' if during['p99_ms'] is None or \
        rest['p99_ms'] is None else f'{during["p99_ms"] / (2 * rest["p99_ms"] + 20.0):.2f}'
    return (f'{results["method"]} recalibration on {results["poses"]} stored poses, solved in '
            f'{results["solve_s"]:.1f} s; targets at {results["rate_hz"]:g} Hz.\n\n'
            + markdown_table(['stream', 'answered', 'sent', 'p50 (ms)', 'p99 (ms)', 'max (ms)',
                              'longest gap (s)'], rows)
            + f'\nUnanswered: {results["unanswered"]}. p99 during / (2 x p99 at rest + 20 ms) '
              f'= {ratio} (target <= 1); longest gap during the solve '
              f'{during["longest_gap_s"]:.3f} s (target <= 0.25 s).\n')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--method', default='auto')
    parser.add_argument('--poses', type=int, default=120)
    parser.add_argument('--rate', type=float, default=20.0, help='targets per second')
    parser.add_argument('--rest', type=float, default=10.0, help='seconds at rest')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    localhost_environment()
    os.environ.setdefault('ROS_DOMAIN_ID', '78')
    result = {**run_record(), **run(args)}
    print(render(result), end='')
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
