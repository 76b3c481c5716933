# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What a once-per-turn joint error term would give beyond the campaign (a floor, not a method).

Issue 39 asks ``lm-relm`` and ``auto`` for at most 0.9x the plain geometric fit on all the
held-out poses where the data has a learnable residual; on the torso twin they reach 0.97-0.99.
Much of that residual is the reading of a revolute joint that errs once per turn (an
encoder's or a gear's eccentricity), ``q + a sin q + b cos q``, which a residual learner
fades out beyond the trained ranges. This bench asks whether a physical term of that form,
fitted with the geometry, carries beyond them, before the project builds one: the plain fit
of ``plain_fit.py`` (numpy and scipy alone, none of calib_ros's code) with and without ``a``
and ``b`` for every revolute joint, on the cases of ``bench_extrapolation.py`` (the torso twin
on other days, the IRB120 + FARO data split by range).

Fitted unregularized the terms ruin the fit: ``b cos q`` is nearly a joint's zero over a
range of a radian or two. So they carry a Gaussian prior of standard deviation ``sigma``
(rad), chosen among ``--sigmas`` and none by leave-one-pose-out CV on the training poses
alone (linearized at the fit, as the project's stage gate does), and the held-out figures of
every sigma are printed beside the choice's. ``--json FILE`` writes them with the commit,
the date and the machine.
"""

import argparse
import json
from pathlib import Path
import sys

from bench_extrapolation import CASES
from common import IRB120_DATA, markdown_table, run_record
import numpy as np
from plain_fit import _jacobian, PlainFit, UrdfChain
from scipy.optimize import least_squares

FLOOR_CASES = ('torso', 'irb120')


class HarmonicChain(UrdfChain):
    """A :class:`UrdfChain` whose revolute joints read ``q + a sin q + b cos q``."""

    def __init__(self, chain):
        self.__dict__.update(chain.__dict__)
        self.n_geometry = chain.n_parameters
        self.revolute = [index for index, link in enumerate(self.movable)
                         if link[0] == 'revolute']
        self.n_parameters = self.n_geometry + 2 * len(self.revolute)

    def position(self, theta, joints) -> np.ndarray:
        """Return the target (N, 3) in the tracker's frame at the true joint angles."""
        actual = np.array(np.atleast_2d(joints), dtype=float)
        harmonics = np.reshape(theta[self.n_geometry:], (-1, 2))
        for (a, b), joint in zip(harmonics, self.revolute):
            angle = actual[:, joint]
            actual[:, joint] = angle + a * np.sin(angle) + b * np.cos(angle)
        return UrdfChain.position(self, theta[:self.n_geometry], actual)


def rms(residual) -> float:
    """Return the RMS distance (m) of residuals (N, 3)."""
    return float(np.sqrt(np.mean(np.sum(np.reshape(residual, (-1, 3)) ** 2, axis=1))))


class HarmonicFit:
    """
    The plain fit's identifiable geometry and the harmonic terms under a prior of ``sigma``.

    ``sigma`` None: the plain fit alone. ``loo_rmse_`` (m) is the fit's linearized
    leave-one-pose-out error on its training poses.
    """

    def __init__(self, chain, sigma=None):
        self.chain, self.sigma = chain, sigma

    def fit(self, joints, measured) -> 'HarmonicFit':
        """Fit on readings (N, n) and points (N, 3) m; return ``self``."""
        plain = PlainFit(self.chain).fit(joints, measured)
        self.model = HarmonicChain(self.chain)
        theta = np.concatenate([plain.theta_, np.zeros(self.model.n_parameters
                                                       - self.model.n_geometry)])
        free = plain.free_ if self.sigma is None else np.concatenate(
            [plain.free_, np.arange(self.model.n_geometry, self.model.n_parameters)])
        # The prior's weight is relative to the plain fit's noise per coordinate.
        residual = plain.predict(joints) - measured
        noise = np.sqrt(np.sum(residual ** 2) / max(residual.size - len(plain.free_), 1))
        prior = np.arange(len(free)) >= len(plain.free_)

        def residuals(x):
            full = theta.copy()
            full[free] = x
            data = (self.model.position(full, joints) - measured).reshape(-1) / noise
            return np.concatenate([data, x[prior] / self.sigma]) if self.sigma else data

        solution = least_squares(residuals, theta[free], method='lm', x_scale='jac')
        self.theta_ = theta.copy()
        self.theta_[free] = solution.x
        self.loo_rmse_ = self._loo(joints, measured, free, noise, prior)
        return self

    def _loo(self, joints, measured, free, noise, prior) -> float:
        """Return the linearized leave-one-pose-out RMS distance (m) on the training poses."""
        data = _jacobian(self.model, self.theta_, joints)[:, free] / noise
        rows = [data] + ([np.eye(len(free))[prior] / self.sigma] if self.sigma else [])
        normal = np.linalg.pinv(np.vstack(rows).T @ np.vstack(rows))
        residual = (self.predict(joints) - measured).reshape(-1, 3)
        left_out = []
        for pose in range(len(joints)):
            block = data[3 * pose:3 * pose + 3]
            leverage = block @ normal @ block.T
            left_out.append(np.linalg.solve(np.eye(3) - leverage, residual[pose]))
        return rms(np.array(left_out))

    def predict(self, joints) -> np.ndarray:
        """Return the fitted arm's points (N, 3)."""
        return self.model.position(self.theta_, joints)


def evaluate(case, sigmas) -> dict:
    """Return one case's held-out RMS (mm) in range, out of range and all, per sigma."""
    train_joints, train_measured = case.train
    test_joints = np.vstack([test[0] for test in case.test_sets.values()])
    test_measured = np.vstack([test[1] for test in case.test_sets.values()])
    in_range = np.concatenate([test[2] for test in case.test_sets.values()])
    row = {'loo': {}}
    for sigma in (None, *sigmas):
        label = 'plain fit' if sigma is None else f'sigma {sigma * 1e3:g} mrad'
        fitted = HarmonicFit(case.plain_model, sigma).fit(train_joints, train_measured)
        error = fitted.predict(test_joints) - test_measured
        row[label] = {'in': rms(error[in_range]) * 1e3, 'out': rms(error[~in_range]) * 1e3,
                      'all': rms(error) * 1e3}
        row['loo'][label] = fitted.loo_rmse_ * 1e3
    chosen = min(row['loo'], key=row['loo'].get)
    row['chosen'] = chosen
    row['by LOO'] = row[chosen]
    return row


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    rows = []
    for case, sets in results['cases'].items():
        labels = [label for label in sets[0] if label not in ('loo', 'chosen')]
        for label in labels:
            ratios = {part: np.mean([row[label][part] / row['plain fit'][part] for row in sets])
                      for part in ('in', 'out', 'all')}
            worst = max(row[label]['all'] / row['plain fit']['all'] for row in sets)
            rows.append([case, label, *(f'{ratios[part]:.3f}' for part in ('in', 'out', 'all')),
                         f'{worst:.3f}'])
        chosen = ', '.join(row['chosen'] for row in sets)
        rows.append([case, 'chosen by LOO', chosen, '', '', ''])
    return markdown_table(['case', 'model', 'in / plain fit', 'out / plain fit',
                           'all / plain fit', 'worst set, all'], rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', default=','.join(FLOOR_CASES))
    parser.add_argument('--sets', type=int, default=5)
    parser.add_argument('--sigmas', default='0.1,0.3,1,3',
                        help="the prior's standard deviations to choose from (mrad)")
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    sigmas = [float(value) * 1e-3 for value in args.sigmas.split(',')]
    results = run_record(sigmas_mrad=args.sigmas)
    results['cases'] = {}
    for name in args.cases.split(','):
        if name == 'irb120' and not IRB120_DATA.exists():
            print(f'{IRB120_DATA} absent: the IRB120 case is skipped')
            continue
        for seed, case in CASES[name](args.sets):
            row = evaluate(case, sigmas)
            results['cases'].setdefault(name, []).append(row)
            print(f'{name} {seed}: chosen {row["chosen"]}; all / plain fit ' + ', '.join(
                f'{label} {row[label]["all"] / row["plain fit"]["all"]:.3f}'
                for label in row if label not in ('loo', 'chosen', 'plain fit')), flush=True)
    print(render(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
