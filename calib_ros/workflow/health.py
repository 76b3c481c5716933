# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Model health: whether the active calibration still holds.

Every dwell sample stored after a model is activated is a *check* of it: the distance between
what the model predicts for the sample's readings and what the tracker measured. The
recalibration that made the model measured the same distance on poses it held out
(:func:`pose_errors`, kept in the model file): as long as the arm is the one that was
calibrated, a check is one more draw of that held-out error.

The test is one-sided Wilcoxon-Mann-Whitney: are the distance errors of the latest checks
(a window) larger, in rank, than the held-out poses' errors? Ranks make it distribution-free:
for exchangeable errors the probability that an unchanged arm gives a p-value below
``alpha`` is ``alpha`` (exact test), whatever the errors' distribution, and the held-out
sample's own size is accounted for. One wild dwell takes the top rank and moves the statistic
by at most the number of held-out poses, a fraction of its spread, so a single outlier alone
does not turn the verdict. Two thresholds give the verdicts: ``warn_alpha`` "drifting",
``error_alpha`` "no longer holds: recalibrate". The window grows where the held-out poses are
few, so that an exact p-value below ``error_alpha`` stays possible (its smallest value is
1 / C(window + poses, poses)). "No longer holds" stays until a recalibration starts a new
history: a knocked arm does not mend, though a later window may rank less clearly; "drifting"
comes and goes with the window.
"""

from dataclasses import dataclass, field
from functools import lru_cache
from math import comb

from calib_ros.errors import ConfigError
import numpy as np

#: Verdicts, from best to worst, and the diagnostics level of each.
UNCHECKED, UNKNOWN, HOLDS, DRIFTING, NO_LONGER_HOLDS = (
    'unchecked', 'unknown', 'holds', 'drifting', 'no longer holds: recalibrate')
LEVELS = {UNCHECKED: 'ok', UNKNOWN: 'ok', HOLDS: 'ok', DRIFTING: 'warn',
          NO_LONGER_HOLDS: 'error'}
#: How many checks of the largest error a verdict lists.
WORST = 5


@dataclass(frozen=True)
class HealthConfig:
    """
    The health test's settings.

    ``window``: the latest checks tested (at least; more where the held-out poses are few):
    short, so that the verdict turns within about a window of dwells after a change.
    ``min_checks``: fewer checks than this are too few to test. ``warn_alpha``,
    ``error_alpha``: the false-alarm probability of each verdict per test on an unchanged arm.
    ``max_window``: the window's bound where the held-out poses are very few.
    """

    window: int = 10
    min_checks: int = 5
    warn_alpha: float = 1e-3
    error_alpha: float = 1e-5
    max_window: int = 40

    def __post_init__(self):
        if not 1 <= self.min_checks <= self.window <= self.max_window:
            raise ConfigError('health: expected 1 <= min_checks <= window <= max_window, got '
                              f'{self.min_checks}, {self.window}, {self.max_window}')
        if not 0 < self.error_alpha <= self.warn_alpha < 1:
            raise ConfigError('health: expected 0 < error_alpha <= warn_alpha < 1, got '
                              f'{self.error_alpha}, {self.warn_alpha}')

    def window_for(self, n_reference: int) -> int:
        """Return the window for ``n_reference`` held-out poses: where ERROR is reachable."""
        window = self.window
        while window < self.max_window and lowest_p(window, n_reference) > self.error_alpha:
            window += 1
        return window


def lowest_p(n_checks: int, n_reference: int) -> float:
    """Return the exact one-sided test's smallest p-value: every check above every pose."""
    return 1.0 / comb(n_checks + n_reference, n_reference)


def pose_errors(errors, labels) -> np.ndarray:
    """
    Return the error vector (K, 3) of the first sample of each of the K poses in ``labels``.

    A check is one dwell, so the reference is one dwell per pose: the mean of a pose's repeats
    is smaller than a dwell's error (the repeats' backlash and noise average out, and the
    checks would be ranked against too small a reference: bench/README.md, Model health), and
    two repeats of one pose are not independent draws.
    """
    errors = np.asarray(errors, dtype=float).reshape(-1, 3)
    _, first = np.unique(np.asarray(labels), return_index=True)
    return errors[first]


@dataclass
class HealthVerdict:
    """What the checks of the active model say, with the figures behind it (mm)."""

    verdict: str
    checks: int
    window: int = 0
    rms_mm: float = float('nan')
    expected_rms_mm: float = float('nan')
    statistic: float = float('nan')
    p_value: float = float('nan')
    warn_alpha: float = float('nan')
    error_alpha: float = float('nan')
    error_reachable: bool = True
    worst: list = field(default_factory=list)

    @property
    def level(self) -> str:
        """Return the diagnostics level: ``ok``, ``warn`` or ``error``."""
        return LEVELS[self.verdict]

    def to_dict(self) -> dict:
        """Return the verdict as plain data (JSON: no NaN, None instead)."""
        def number(value):
            return None if not np.isfinite(value) else float(value)
        return {'verdict': self.verdict, 'level': self.level, 'checks': self.checks,
                'window': self.window, 'rms_mm': number(self.rms_mm),
                'expected_rms_mm': number(self.expected_rms_mm),
                'statistic': {'name': 'Mann-Whitney U (window checks > held-out poses)',
                              'value': number(self.statistic),
                              'p_value': number(self.p_value)},
                'threshold': {'warn_p': number(self.warn_alpha),
                              'error_p': number(self.error_alpha),
                              'error_reachable': self.error_reachable},
                'worst': self.worst}


def assess(reference, check_errors, sample_ids=None, joints=None,
           config: HealthConfig = HealthConfig(), previous=()) -> HealthVerdict:
    """
    Return the verdict of the checks ``check_errors`` (M, 3) m, oldest first.

    ``reference``: the held-out poses' error vectors (K, 3) m of the recalibration that made
    the model (None or empty: nothing to compare with, verdict ``unknown``). ``sample_ids``
    and ``joints`` (M, n) name the worst checks in the verdict. ``previous``: the verdicts
    after the earlier checks, which "no longer holds" outlasts.
    """
    checks = np.asarray(check_errors, dtype=float).reshape(-1, 3)
    n = len(checks)
    distances = np.linalg.norm(checks, axis=1)
    ids = np.arange(n) if sample_ids is None else np.asarray(sample_ids)
    worst = [{'sample_id': int(ids[i]), 'error_mm': float(distances[i] * 1e3),
              **({} if joints is None else {'joints': [float(v) for v in joints[i]]})}
             for i in np.argsort(-distances, kind='stable')[:WORST]]
    if reference is None or not len(reference):
        return HealthVerdict(UNKNOWN, n, worst=worst)
    expected = np.linalg.norm(np.asarray(reference, dtype=float).reshape(-1, 3), axis=1)
    window = config.window_for(len(expected))
    tested = distances[-window:]
    verdict = HealthVerdict(
        UNCHECKED, n, window=window, rms_mm=_rms_mm(tested), expected_rms_mm=_rms_mm(expected),
        warn_alpha=config.warn_alpha, error_alpha=config.error_alpha,
        error_reachable=lowest_p(window, len(expected)) <= config.error_alpha, worst=worst)
    if n < config.min_checks:
        return verdict
    verdict.statistic, verdict.p_value = rank_test_greater(tested, expected)
    verdict.verdict = NO_LONGER_HOLDS if verdict.p_value <= config.error_alpha or \
        NO_LONGER_HOLDS in previous else DRIFTING if verdict.p_value <= config.warn_alpha \
        else HOLDS
    return verdict


def rank_test_greater(tested, expected) -> tuple:
    """
    Return (U, p) of the exact one-sided Mann-Whitney test: ``tested`` ranks above ``expected``.

    What ``scipy.stats.mannwhitneyu(tested, expected, alternative='greater', method='exact')``
    returns (test_health compares the two): U counts the pairs with the tested value larger,
    a tie as one half, and p is the probability of at least U (its integer part) among
    untied samples of those sizes. Written out here because a verdict is made after every
    dwell, and again for each check of a history the calibrator reads back, and on samples
    this small SciPy's input handling costs many times the test itself.
    """
    tested = np.asarray(tested, dtype=float)
    expected = np.sort(np.asarray(expected, dtype=float))
    if np.isnan(tested).any() or np.isnan(expected).any():
        return float('nan'), float('nan')
    below = np.searchsorted(expected, tested, side='left')
    not_above = np.searchsorted(expected, tested, side='right')
    statistic = float(np.sum(below + not_above)) / 2
    return statistic, float(_u_survival(len(tested), len(expected))[int(statistic)])


@lru_cache(maxsize=32)
def _u_survival(m: int, n: int) -> np.ndarray:
    """
    Return P(U >= u), u = 0 .. m n, for untied samples of ``m`` and ``n`` under the null.

    The number of orderings with each U are the coefficients of the Gaussian binomial
    coefficient C(m + n, m)_q, the product over i = 1 .. m of (1 - q^(n + i)) / (1 - q^i):
    built factor by factor, in Python's exact integers.
    """
    counts = np.zeros(m * n + 1, dtype=object)   # Python's 0s
    counts[0] = 1
    for i in range(1, m + 1):
        step = n + i
        counts[step:] = counts[step:] - counts[:-step]       # times (1 - q^(n + i))
        for start in range(i):
            counts[start::i] = np.cumsum(counts[start::i])   # divided by (1 - q^i)
    at_least = np.cumsum(counts[::-1])[::-1]
    total = comb(m + n, m)
    return np.array([int(ways) / total for ways in at_least])


def verdicts_along(reference, check_errors, config: HealthConfig = HealthConfig(),
                   previous=()) -> list:
    """
    Return the verdict after each of ``check_errors`` (M, 3) m, the history as it went.

    ``previous``: the verdicts of the checks before them, whose errors begin ``check_errors``
    (those are not assessed again).
    """
    checks = np.asarray(check_errors, dtype=float).reshape(-1, 3)
    verdicts = list(previous)
    for end in range(len(verdicts) + 1, len(checks) + 1):
        verdicts.append(assess(reference, checks[:end], config=config,
                               previous=verdicts).verdict)
    return verdicts[len(previous):]


def _rms_mm(distances) -> float:
    return float(np.sqrt(np.mean(np.square(distances))) * 1e3) if len(distances) else \
        float('nan')
