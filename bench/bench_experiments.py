# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The two papers' headline experiments on the twins, as ``python -m calib_ros experiment`` runs them.

Method A's Table 4 on the roof-bolter twin (seed 0, split by sample, every method but
``auto``) against the design model, and the Adjoint paper's Table 2 on the iiwa twin (seed 0,
60 training and 815 test poses) against the measured error; ``--json`` writes both with the
commit, the date and the machine (``bench/results/experiments.json``), which
``bench/render_results.py`` renders to the docs.

One twin is one draw: a change of the methods moves seed 0's Table 4 by a few per cent either
way. ``--seeds N`` also runs Table 4 on the twins of seeds 0 .. N - 1, split by sample and by
pose, and gives each method's RMSE total over them (mean, range, and each seed's): what a
change is judged by.
"""

import argparse
import json
from pathlib import Path
import statistics
import sys

from calib_ros.sim.paper import adjoint as adjoint_paper, elga_relm as elga_relm_paper
from calib_ros.sim.twin_config import TwinConfig
from common import listed, markdown_table, run_record

#: Table 4's rows as the docs name them, in order.
TABLE4_ROWS = {'before': 'Before calibration', 'elga': 'After ELGA',
               'elga-relm': 'After ELGA-RELM', 'adjoint-ridge': 'Method B, adjoint-ridge',
               'adjoint-lasso': 'Method B, adjoint-lasso',
               'adjoint-elasticnet': 'Method B, adjoint-elasticnet', 'lm': 'lm',
               'lm-relm': 'lm-relm', 'floor': 'Twin floor'}
#: The Adjoint paper's Table 2 columns as the docs name them, in order.
TABLE2_COLUMNS = {'measured': 'measured', 'constant': 'constant errors', 'ridge': 'Ridge',
                  'lasso': 'LASSO', 'elasticnet': 'Elastic Net',
                  'elasticnet, paper stages': 'Elastic Net, paper stages'}


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    table4 = results['table4']
    rows = [[label, listed(table4['rows'][key]['rmse'], '{:.2f}'),
             listed(table4['rows'][key]['maxe'], '{:.2f}'),
             f'{table4["rows"][key]["rmse_total"]:.2f}']
            for key, label in TABLE4_ROWS.items() if key in table4['rows']]
    text = (f"Method A's Table 4 (`python -m calib_ros experiment --no-auto`): the roof-bolter "
            f'twin, seed {table4["seed"]}, split by {table4["split"]}, {table4["n_train"]} '
            f'train / {table4["n_test"]} test samples; mm:\n\n'
            + markdown_table(['', 'RMSE x, y, z', 'MAXE x, y, z', 'RMSE total'], rows))
    table2 = results['adjoint_table2']
    columns = [key for key in TABLE2_COLUMNS if key in table2['rows']]
    rows = [[statistic, *(f'{table2["rows"][key][statistic]:.3f}' for key in columns)]
            for statistic in ('mean', 'std', 'max')]
    rows.append(['mean reduction', *(
        '' if key == 'measured' else f'{table2["reduction_pct_mean"][key]:.1f} %'
        for key in columns)])
    text += ("\nThe Adjoint paper's Table 2 (`python -m calib_ros experiment --paper "
             f'adjoint`): the iiwa twin, seed {table2["seed"]}, {table2["n_train"]} '
             f'training and {table2["n_test"]} test poses; distance error, mm:\n\n'
             + markdown_table(['', *(TABLE2_COLUMNS[key] for key in columns)], rows))
    over = results.get('table4_seeds')
    if over:
        splits = list(over['splits'])
        rows = [[TABLE4_ROWS[key], *(f'{over["splits"][split][key]["mean"]:.3f} '
                                     f'({over["splits"][split][key]["min"]:.3f} - '
                                     f'{over["splits"][split][key]["max"]:.3f})'
                                     for split in splits)]
                for key in TABLE4_ROWS if all(key in over['splits'][split] for split in splits)]
        text += (f'\nTable 4 over the twins of seeds 0 - {over["seeds"] - 1} (`--seeds '
                 f'{over["seeds"]}`): RMSE total, mm, mean over the seeds (range):\n\n'
                 + markdown_table(['', *(f'split by {split}' for split in splits)], rows))
    return text


def over_seeds(tables) -> dict:
    """Return each row's RMSE total over ``tables`` (Table 4 of each seed): mean, range, each."""
    by_row = {}
    for table in tables:
        for key, row in table['rows'].items():
            by_row.setdefault(key, []).append(row['rmse_total'])
    return {key: {'mean': statistics.fmean(values), 'min': min(values), 'max': max(values),
                  'per_seed': values} for key, values in by_row.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=1,
                        help='Table 4 also over the twins of seeds 0 .. N - 1, both splits')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error('--seeds must be at least 1')
    table4 = elga_relm_paper.table4(TwinConfig())
    table2 = adjoint_paper.table2(adjoint_paper.paper_twin_config(0))
    del table2['distances']
    before, after = table4['rows']['before'], table4['rows']['elga-relm']
    print(f'Table 4: RMSE total {before["rmse_total"]:.2f} mm before, '
          f'{after["rmse_total"]:.2f} mm after ELGA-RELM -> '
          f'{before["rmse_total"] / after["rmse_total"]:.1f}x lower; twin floor '
          f'{table4["rows"]["floor"]["rmse_total"]:.2f} mm')
    measured, ridge = table2['rows']['measured'], table2['rows']['ridge']
    print(f'Adjoint Table 2: mean distance error {measured["mean"]:.3f} mm measured, '
          f'{ridge["mean"]:.3f} mm after adjoint-ridge -> '
          f'{measured["mean"] / ridge["mean"]:.1f}x lower')
    figures = {'table4': table4, 'adjoint_table2': table2}
    if args.seeds > 1:
        # Seed 0 split by sample is the table above.
        splits = {split: over_seeds([
            table4 if (seed, split) == (0, table4['split']) else
            elga_relm_paper.table4(TwinConfig(seed=seed), split=split)
            for seed in range(args.seeds)]) for split in ('sample', 'pose')}
        figures['table4_seeds'] = {'seeds': args.seeds, 'splits': splits}
        for split, rows in splits.items():
            print(f'Table 4 over seeds 0 - {args.seeds - 1}, split by {split}: RMSE total mean '
                  + ', '.join(f'{key} {rows[key]["mean"]:.3f}' for key in TABLE4_ROWS
                              if key in rows) + ' mm')
    if args.json:
        results = run_record(**figures)
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
