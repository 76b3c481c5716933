# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
ELGA speed: ours against a DEAP genetic algorithm with the same objective, in the same run.

Targets (issue 2): ELGA 30 x 50 on 300 samples <= 20 ms and >= 5x faster than DEAP with the
same objective, population and generations; ELGA 1000 x 50 <= 1 s. The paper's MATLAB run
took 114 s (30 x 50) and 4164 s (1000 x 50).

    python bench/bench_elga.py [--repeats N]
"""

import argparse
import json
from pathlib import Path
import random

from calib_ros.methods.elga import minimize_elga, PAPER_BIT_WIDTHS
from calib_ros.methods.registry import make_method
from common import markdown_table, median_seconds, paper_problem, run_record
from deap import algorithms, base, creator, tools
import numpy as np
from threadpoolctl import threadpool_limits


def deap_ga(objective, pop_size, generations, seed):
    """Run the paper's plain GA in DEAP: roulette, one-point crossover 0.9, bit flips 0.1."""
    coding_weights = []
    for width in PAPER_BIT_WIDTHS:
        coding_weights.append([2 ** (width - 2 - b) for b in range(width - 1)])

    def decode(individual):
        values, start = [], 0
        for width, weights in zip(PAPER_BIT_WIDTHS, coding_weights):
            sign = -1.0 if individual[start] else 1.0
            bits = individual[start + 1:start + width]
            magnitude = sum(w * bit for w, bit in zip(weights, bits))
            values.append(sign * magnitude * 1e-3)
            start += width
        return values

    def evaluate(individual):
        rmse = objective(np.array([decode(individual)]))[0]
        return (max(0.1 - rmse, 0.0),)

    if not hasattr(creator, 'FitnessMaxELGA'):
        creator.create('FitnessMaxELGA', base.Fitness, weights=(1.0,))
        creator.create('IndividualELGA', list, fitness=creator.FitnessMaxELGA)
    toolbox = base.Toolbox()
    rng = random.Random(seed)
    toolbox.register('bit', rng.randint, 0, 1)
    toolbox.register('individual', tools.initRepeat, creator.IndividualELGA, toolbox.bit,
                     sum(PAPER_BIT_WIDTHS))
    toolbox.register('population', tools.initRepeat, list, toolbox.individual)
    toolbox.register('evaluate', evaluate)
    toolbox.register('mate', tools.cxOnePoint)
    toolbox.register('mutate', tools.mutFlipBit, indpb=0.1)
    toolbox.register('select', tools.selRoulette)
    random.seed(seed)
    population = toolbox.population(n=pop_size)
    algorithms.eaSimple(population, toolbox, cxpb=0.9, mutpb=1.0, ngen=generations - 1,
                        verbose=False)
    return max(ind.fitness.values[0] for ind in population)


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    rows = [[label, f'{seconds * 1e3:.2f}', '' if target is None else f'<= {target * 1e3:.0f}']
            for label, seconds, target in results['ga_seconds']]
    rows += [[f'fit {name}', f'{seconds * 1e3:.2f}', f'{seconds / results["fits_s"]["elga"]:.2f}x '
              'ELGA'] for name, seconds in results['fits_s'].items()]
    return (f'Median of {results["repeats"]} runs on {results["n_samples"]} training samples; '
            f'DEAP / ours (30 x 50): {results["deap_over_ours"]:.1f}x (target >= 5x):\n\n'
            + markdown_table(['', 'ms', 'target'], rows))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=20)
    parser.add_argument('--no-auto', action='store_true',
                        help='leave out the auto fit (about 45 s: its CV fits every method)')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    _, _, objective = paper_problem()
    print(f'ELGA benchmark: {objective.n_samples} training samples, median of {args.repeats} runs')

    def ours(pop_size):
        return lambda: minimize_elga(objective, resolution=1e-3, error_limit=0.1,
                                     pop_size=pop_size, maxiter=50, rng=0)

    ours_30 = median_seconds(ours(30), args.repeats)
    with threadpool_limits(1):
        ours_30_single = median_seconds(ours(30), args.repeats)
    deap_30 = median_seconds(lambda: deap_ga(objective, 30, 50, 0), max(3, args.repeats // 4))
    ours_1000 = median_seconds(ours(1000), max(3, args.repeats // 4))
    rows = [
        ('ELGA 30 x 50 (ours)', ours_30, 0.020),
        ('ELGA 30 x 50 (ours, 1 BLAS thread)', ours_30_single, 0.020),
        ('GA 30 x 50 (DEAP, same objective)', deap_30, None),
        ('ELGA 1000 x 50 (ours)', ours_1000, 1.0),
    ]
    for label, seconds, target in rows:
        verdict = '' if target is None else (
            f'  target <= {target * 1e3:.0f} ms: {"met" if seconds <= target else "MISSED"}')
        print(f'  {label:38s} {seconds * 1e3:9.2f} ms{verdict}')
    ratio = deap_30 / ours_30
    print(f'  DEAP / ours (30 x 50): {ratio:.1f}x  target >= 5x: '
          f'{"met" if ratio >= 5 else "MISSED"}')
    print(f'  paper MATLAB 30 x 50: 114 s -> {114.0 / ours_30:,.0f}x faster here')
    # The other identification methods on the same training samples, against ELGA.
    _, experiment, _ = paper_problem()
    train = experiment.train

    def fit(name):
        return make_method(name, seed=0).fit(train.readings, train.measured)

    with threadpool_limits(1):
        fits = {name: median_seconds(lambda name=name: fit(name), repeats)
                for name, repeats in (('elga', args.repeats), ('lm', args.repeats),
                                      ('lm-relm', max(3, args.repeats // 4)),
                                      *([] if args.no_auto else [('auto', 1)]))}
    for name, seconds in fits.items():
        print(f'  fit {name:34s} {seconds * 1e3:9.2f} ms  ({seconds / fits["elga"]:.2f}x ELGA)')
    if args.json:
        results = run_record(repeats=args.repeats, n_samples=objective.n_samples,
                             ga_seconds=rows, deap_over_ours=ratio, fits_s=fits)
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')


if __name__ == '__main__':
    main()
