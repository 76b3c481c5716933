# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Heal a knocked arm from its check dwells, with no new campaign: the choice and the test.

The changes a knock makes and their fits are :mod:`calib_ros.methods.healed`'s. :func:`heal`
takes the candidate of the lowest error on the check dwells left out one at a time (of equal
errors, the one of fewer numbers: a joint's zero, then the tool point, then the base). Left
out, a change of more numbers pays for its freedom already; made to beat the simpler ones
clearly besides, the tool point lost to a joint's zero that explained a moved tool point
only in part (``bench/bench_heal.py``). It heals only where all of these hold, as strictly as
a recalibration is accepted:

1. the dwells are enough (:data:`MIN_DWELLS`), the change is told above its own spread (a
   chi-square test at :data:`CHANGE_ALPHA`), and that spread moves the healed model's
   predictions by at most :data:`PRECISION` of the model's held-out error (so that the heal
   is nearly as good as the arm before the knock, not only better than the knocked model);
   else it says how many more dwells the change's spread asks for (it falls as one over the
   square root of their number); and no other change explains the dwells as well while
   predicting otherwise where the campaign trained (:data:`RIVAL_TOLERANCE`);
2. the healed model is clearly better than the active one on dwells it did not see: its
   leave-one-out errors against the active model's errors on the same dwells, paired
   (:func:`~calib_ros.methods.selection.clearly_better`);
3. one change explains the checks: the healed leave-one-out errors pass the health test
   against the model's held-out poses (:mod:`calib_ros.workflow.health`), where the active
   model's checks turned it. Else the verdict stays "no longer holds: recalibrate".

:func:`heal_detached` runs it on plain data in the calibrator's worker.
"""

from dataclasses import dataclass, field
import math

from calib_ros.methods.healed import (
    changed, changes_of, fit_change, HealedModel, loo_errors)
from calib_ros.methods.selection import clearly_better
from calib_ros.workflow.health import assess, HealthConfig, NO_LONGER_HOLDS
from calib_ros.workflow.model_io import model_document, model_from_document
from calib_ros.workflow.recalibration import model_id_of
import numpy as np
from threadpoolctl import threadpool_limits

#: A change is told from none where its chi-square is beyond this false-alarm level.
CHANGE_ALPHA = 1e-3
#: Fewer check dwells than this tell nothing of a change.
MIN_DWELLS = 12
#: The change's spread may move the predictions by at most this share of the model's
#: held-out RMS error (in quadrature, a few per cent more error).
PRECISION = 0.3
#: Two changes that the dwells cannot tell apart may differ by this share of the held-out
#: RMS error over the workspace: healed by the wrong one, the error grows by at most a
#: tenth (in quadrature: sqrt(1 + 0.45^2) = 1.1).
RIVAL_TOLERANCE = 0.45


@dataclass
class HealResult:
    """What :func:`heal` found, like SciPy's OptimizeResult: the healed model, or why not."""

    success: bool
    message: str
    model: object = None     # the HealedModel (None where it does not heal)
    change: object = None    # the best candidate (a Change)
    delta: np.ndarray = None
    sigma: np.ndarray = None
    text: str = ''           # the change in words
    n_dwells: int = 0
    dwells_needed: int = 0   # more check dwells the change's spread asks for (0: enough)
    candidates: list = field(default_factory=list)   # each one's leave-one-out RMS (m)
    active_rmse: float = float('nan')       # the active model's, on the dwells (m)
    healed_loo_rmse: float = float('nan')   # the healed model's, leave-one-out (m)
    verdict: str = ''        # the health test of the healed leave-one-out errors

    def to_dict(self) -> dict:
        """Return JSON types (m on the interface)."""
        return {'success': self.success, 'message': self.message, 'text': self.text,
                'change': None if self.change is None else {
                    **self.change.to_dict(), 'delta': self.delta.tolist(),
                    'sigma': self.sigma.tolist()},
                'n_dwells': self.n_dwells, 'dwells_needed': self.dwells_needed,
                'candidates': self.candidates, 'active_rmse_m': self.active_rmse,
                'healed_loo_rmse_m': self.healed_loo_rmse, 'verdict': self.verdict}


def heal(model, joints, positions, reference, health_config=None,
         workspace=None) -> HealResult:
    """
    Heal ``model`` from check dwells (readings (N, n), measured points (N, 3) m).

    ``reference`` (K, 3) m: the model's errors at the poses its recalibration held out: what
    an unchanged arm's dwells scatter like (module docstring for the test). ``workspace``
    ((n,), (n,)): the joints' ranges where the model is used, over which two changes that the
    dwells cannot tell apart are compared (default: the joint limits).
    """
    joints, positions = np.asarray(joints, dtype=float), np.asarray(positions, dtype=float)
    reference = np.asarray(reference, dtype=float).reshape(-1, 3)
    kinematics, n = model.kinematics, len(joints)
    if n < MIN_DWELLS:
        return HealResult(False, f'{n} check dwells tell nothing of a change: at least '
                          f'{MIN_DWELLS} are needed, {MIN_DWELLS - n} more', n_dwells=n,
                          dwells_needed=MIN_DWELLS - n)
    # A dwell of the unchanged arm scatters about the model's prediction as its held-out
    # poses did: the weights of the fits.
    noise = np.maximum(np.sqrt(np.mean(reference ** 2, axis=0)), 1e-5)
    active = np.sum((model.predict(joints) - positions) ** 2, axis=1)
    rows = [(change, loo_errors(model, change, joints, positions, noise))
            for change in changes_of(kinematics)]
    rows.sort(key=lambda row: (float(np.sum(row[1])), row[0].size))
    change, loo = rows[0]
    delta, covariance = fit_change(model, change, joints, positions, noise)
    sigma = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    result = HealResult(False, '', None, change, delta, sigma,
                        change.describe(kinematics, delta, sigma), n,
                        candidates=[{'change': each.label(kinematics),
                                     'loo_rmse_m': float(np.sqrt(np.mean(errors)))}
                                    for each, errors in rows],
                        active_rmse=float(np.sqrt(np.mean(active))),
                        healed_loo_rmse=float(np.sqrt(np.mean(loo))))
    # The health test of the healed model, as its checks would have run: on its errors at
    # dwells it did not see, against the same reference.
    distances = np.zeros((n, 3))
    distances[:, 0] = np.sqrt(loo)
    result.verdict = assess(reference, distances, np.arange(n), joints,
                            health_config or HealthConfig()).verdict
    chi_square = float(delta @ np.linalg.pinv(covariance) @ delta)
    threshold = _chi_square_quantile(change.size)
    held_out = float(np.sqrt(np.mean(np.sum(reference ** 2, axis=1))))
    spread = _position_spread(model, change, delta, covariance, joints)
    if chi_square < threshold or spread > PRECISION * held_out:
        # The change's spread falls as the square root of the dwells: this many tell it.
        told = n * threshold / chi_square if chi_square > 0 else math.inf
        precise = n * (spread / (PRECISION * held_out)) ** 2
        needed = max(told, precise)
        result.dwells_needed = math.ceil(needed) - n if math.isfinite(needed) else 0
        result.message = (
            f'too few check dwells to heal: the best change, {result.text}, is '
            + ('within its spread' if chi_square < threshold else
               f'told, but its spread still moves the predictions by {spread * 1e3:.2f} mm')
            + f' on {n} dwells; '
            + (f'about {result.dwells_needed} more are needed' if math.isfinite(needed) else
               'no change is seen yet'))
        return result
    rival = _rival(model, change, delta, loo, rows, joints, positions, noise, held_out,
                   kinematics.joint_limits.T if workspace is None else workspace)
    if rival is not None:
        result.message = (f'too few check dwells to heal: they cannot tell the best change, '
                          f'{result.text}, from {rival}, and the two differ over the workspace '
                          'by more than the heal may: more dwells, at other poses, are needed')
        return result
    rmse = f'{result.healed_loo_rmse * 1e3:.2f} mm against {result.active_rmse * 1e3:.2f} mm'
    if not clearly_better(loo, active):
        result.message = (f'not healed: the best change, {result.text}, is not clearly better '
                          f'than the active model on check dwells it did not see (leave-one-'
                          f'out RMS {rmse})')
        return result
    if result.verdict == NO_LONGER_HOLDS:
        result.message = (f'{NO_LONGER_HOLDS}: the checks do not support one change (the best, '
                          f'{result.text}, leaves them at {result.healed_loo_rmse * 1e3:.2f} mm '
                          f'RMS where the model held out {held_out * 1e3:.2f} mm)')
        return result
    result.success = True
    result.model = HealedModel(model, change, delta, sigma)
    result.message = f'healed: {result.text}, from {n} check dwells (leave-one-out RMS {rmse})'
    return result


#: Poses over the joint limits where two changes' predictions are compared.
WORKSPACE_POSES = 200
#: A change better than another by fewer standard errors than this (paired, left out) is
#: not told from it.
RIVAL_T = 1.0


def _rival(model, change, delta, loo, candidates, joints, positions, noise, held_out,
           workspace):
    """
    Return a change the dwells cannot tell from ``change`` but which heals otherwise, or None.

    ``candidates``: (change, leave-one-out squared errors) pairs, ``change``'s among them, the
    one of the lowest error left out. A rival, of no more numbers, explains the dwells about
    as well, left out one at a time: ``change`` is not better by one standard error of their
    paired difference (:data:`RIVAL_T`). (One of more numbers and no lower error is
    ``change`` with freedom to spare.) And fitted on them, it predicts other
    points than ``change`` over the ``workspace`` (low, high): by more than
    :data:`RIVAL_TOLERANCE` of the held-out error, RMS. Where two changes move the points
    alike wherever the model is used (a sensor's zero and a link length along it), either
    heals.
    """
    kinematics = model.kinematics
    low, high = (np.asarray(bound, dtype=float) for bound in workspace)
    poses = np.random.default_rng(0).uniform(low, high, (WORKSPACE_POSES, len(low)))
    ours = changed(model, change, delta, poses)
    for other, errors in candidates:
        if other == change or other.size > change.size or \
                clearly_better(loo, errors, RIVAL_T):
            continue
        other_delta, _ = fit_change(model, other, joints, positions, noise)
        theirs = changed(model, other, other_delta, poses)
        if np.sqrt(np.mean(np.sum((ours - theirs) ** 2, axis=1))) > RIVAL_TOLERANCE * held_out:
            return other.describe(kinematics, other_delta,
                                  np.zeros(other.size)).rsplit(' (sigma', 1)[0]
    return None


def _position_spread(model, change, delta, covariance, joints) -> float:
    """Return the RMS position spread (m) at ``joints`` that the change's covariance makes."""
    step = 1e-6
    columns = []
    for index in range(len(delta)):
        shifted = np.array(delta, dtype=float)
        shifted[index] += step
        columns.append((changed(model, change, shifted, joints)
                        - changed(model, change, delta, joints)) / step)
    jacobian = np.stack(columns, axis=2)                                   # (N, 3, k)
    variance = np.einsum('nik,kl,nil->n', jacobian, covariance, jacobian)
    return float(np.sqrt(np.mean(variance)))


def _chi_square_quantile(dof) -> float:
    from scipy.stats import chi2   # here: the nodes that import this module need it seldom
    return float(chi2.ppf(1.0 - CHANGE_ALPHA, dof))


def heal_detached(document, joints, positions, robot, health_config=None) -> tuple:
    """
    Run :func:`heal` on the active model's ``document`` and plain arrays (for a worker).

    Return (the healed model's document or None, its id or None, the result's JSON types).
    The healed document keeps the active one's held-out errors (``validation``) and reach:
    the change moves none of them, and its checks are tested against the same reference.
    """
    model = model_from_document(document, robot)
    reference = np.asarray(document['validation']['pose_errors_m'], dtype=float)
    with threadpool_limits(limits=1, user_api='blas'):
        result = heal(model, joints, positions, reference, health_config,
                      trained_ranges(document))
    if not result.success:
        return None, None, result.to_dict()
    healed = model_document(result.model, _Trained(document), document.get('training'))
    for key in ('validation', 'beyond_campaign'):
        if key in document:
            healed[key] = document[key]
    healed['healed_from'] = {'model_id': model_id_of(document), 'n_dwells': len(joints)}
    return healed, model_id_of(healed), result.to_dict()


def trained_ranges(document):
    """Return the (low, high) joint ranges the document's campaign trained on, or None."""
    reach = document.get('beyond_campaign')
    if not reach:
        return None
    ranges = np.array([row['trained'] for row in reach['joints']], dtype=float)
    return ranges[:, 0], ranges[:, 1]


class _Trained:
    """The training data of a healed model's document: the active model's, as it recorded."""

    def __init__(self, document):
        self._data = document['data']

    def __len__(self) -> int:
        return int(self._data['n'])

    def fingerprint(self) -> str:
        """Return the active model's training data's fingerprint."""
        return str(self._data['sha256'])
