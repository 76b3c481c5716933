# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
``calibrate --method auto`` against ``calibrate --method lm``, as a user runs them.

Both commands run as processes of their own on the same training CSV (process start, imports
and the model file included), one after the other, ``--repeats`` times each; the bench prints
the median wall times and their ratio. Targets: auto <= 15 s on the twin's 300 samples and
<= 10x the lm command. ``--data`` and ``--robot`` time another data set (the IRB120's, say).
"""

import argparse
import json
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

from common import markdown_table, run_record


def timed(command) -> float:
    """Run ``command``; return its wall time (s); raise if it fails."""
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--data', help='training CSV (default: the twin, 300 samples)')
    parser.add_argument('--robot', default='roof_bolter')
    parser.add_argument('--estimate', action='store_true',
                        help='--estimate-base --estimate-tool (points in a tracker frame)')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    cli = [sys.executable, '-m', 'calib_ros']
    with tempfile.TemporaryDirectory(prefix='bench_auto_') as scratch:
        scratch = Path(scratch)
        data = args.data
        if data is None:
            subprocess.run([*cli, 'simulate', '--out', str(scratch)], check=True,
                           stdout=subprocess.DEVNULL)
            data = scratch / 'train.csv'
        extra = ['--estimate-base', '--estimate-tool'] if args.estimate else []
        times = {}
        for method in ('lm', 'auto'):
            command = [*cli, 'calibrate', '--data', str(data), '--out',
                       str(scratch / f'{method}.json'), '--method', method, '--robot',
                       args.robot, *extra]
            times[method] = statistics.median(timed(command) for _ in range(args.repeats))
        samples = len(Path(data).read_text(encoding='utf-8').splitlines()) - 1
    print(f'{samples} samples, {args.robot}: calibrate --method lm {times["lm"]:.2f} s, '
          f'--method auto {times["auto"]:.2f} s (median of {args.repeats}); auto / lm = '
          f'{times["auto"] / times["lm"]:.1f}x (target <= 10x; auto <= 15 s on 300 samples)')
    if args.json:
        results = run_record(samples=samples, robot=args.robot, estimate=args.estimate,
                             repeats=args.repeats, calibrate_s=times)
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    times = results['calibrate_s']
    return (f'`calibrate` on {results["samples"]} samples of {results["robot"]}, median of '
            f'{results["repeats"]} runs; auto / lm {times["auto"] / times["lm"]:.1f}x '
            '(target <= 10x):\n\n'
            + markdown_table(['method', 's'], [[f'`{name}`', f'{seconds:.2f}']
                                               for name, seconds in times.items()]))


if __name__ == '__main__':
    sys.exit(main())
