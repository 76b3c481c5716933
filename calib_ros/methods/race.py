# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The race of ``auto``'s candidates through the folds: their errors, and which still run.

:class:`~calib_ros.methods.auto.AutoCalibration` fits the candidates fold by fold and
records each fold's squared errors here; from the third fold on, a candidate clearly worse
than the leader leaves, and one left early that is better than the choice comes back.
"""

from calib_ros.methods.selection import clearly_better
import numpy as np

#: How much worse (RMSE, on the same folds) than the leader a candidate of ``auto`` must be,
#: besides clearly worse fold by fold, to leave the race (from its third fold on).
RACE_MARGIN = 1.05


class Race:
    """
    The folds' squared errors of ``auto``'s candidates, and which of them still run.

    A candidate leaves the race only when it is clearly worse than the leader, the one of
    the lowest mean error over the folds they both ran: by :func:`clearly_better` on the
    per-fold mean squared errors, and by more than :data:`RACE_MARGIN`.
    """

    def __init__(self, labels, fold_sizes):
        self.labels = list(labels)
        self.sizes = np.asarray(fold_sizes, dtype=float)
        self.sse = {label: {} for label in labels}     # label -> {fold: squared error}
        self.failed = {}                                # label -> (fold, why)
        self.dropped = {}                               # label -> why

    def record(self, label, fold, squared, error):
        """Record one fold's result of a candidate: its squared errors, or why it failed."""
        if error is not None:
            self.failed[label] = (fold, error)
        else:
            self.sse[label][fold] = float(np.sum(squared))

    def running(self) -> list:
        """Return the candidates neither failed nor dropped."""
        return [label for label in self.labels
                if label not in self.failed and label not in self.dropped]

    def needs(self, label, fold) -> bool:
        """Return whether ``label`` runs and has no result on ``fold`` yet."""
        return label in self.running() and fold not in self.sse[label]

    def _mse(self, label, folds) -> np.ndarray:
        return np.array([self.sse[label][fold] / self.sizes[fold] for fold in folds])

    def _cv(self, label, folds=None) -> float:
        folds = sorted(self.sse[label]) if folds is None else folds
        return float(np.sqrt(sum(self.sse[label][fold] for fold in folds)
                             / self.sizes[list(folds)].sum()))

    def drop_the_clearly_worse(self, n_folds):
        """After ``n_folds`` folds, take out each candidate clearly worse than the leader."""
        folds = list(range(n_folds))
        running = [label for label in self.running() if len(self.sse[label]) == n_folds]
        if len(running) < 2:
            return
        leader = min(running, key=lambda label: self._cv(label, folds))
        margin = RACE_MARGIN * self._cv(leader, folds)
        for label in running:
            if label == leader or self._cv(label, folds) <= margin:
                continue
            if clearly_better(self._mse(leader, folds), self._mse(label, folds)):
                self.dropped[label] = (
                    f'dropped after {n_folds} folds: clearly worse than {leader} on them '
                    f'(CV {self._cv(label, folds) * 1e3:.3f} mm against '
                    f'{self._cv(leader, folds) * 1e3:.3f} mm, paired over the folds)')

    def _complete(self) -> list:
        return [label for label in self.running() if len(self.sse[label]) == len(self.sizes)]

    def resumable(self) -> list:
        """
        Take back into the race each dropped candidate that may beat the choice after all.

        That is one better than the choice on the folds they share, or better on its own
        folds than the choice on all of them: the leader it was dropped against may have
        fallen behind on the folds after.
        """
        complete = self._complete()
        if not complete:
            return []
        chosen = min(complete, key=self._cv)
        resumed = [label for label in self.dropped
                   if self._cv(label) < max(self._cv(chosen, sorted(self.sse[label])),
                                            self._cv(chosen))]
        for label in resumed:
            del self.dropped[label]
        return resumed

    def ranking(self) -> list:
        """Return a row per candidate, best first: its CV over the folds it ran, and why."""
        rows = []
        for label in self.labels:
            done = len(self.sse[label])
            folds = sorted(self.sse[label])
            row = {'method': label, 'cv_rmse': None, 'folds': done,
                   'fold_samples': [int(self.sizes[fold]) for fold in folds],
                   'fold_rmse': [float(np.sqrt(self.sse[label][fold] / self.sizes[fold]))
                                 for fold in folds]}
            if label in self.failed:
                fold, why = self.failed[label]
                row.update(error=why, stopped=f'failed in fold {fold + 1}: {why}')
                if done:
                    row['cv_rmse_partial'] = self._cv(label)
            elif label in self.dropped:
                row.update(cv_rmse_partial=self._cv(label), stopped=self.dropped[label])
            else:
                row.update(cv_rmse=self._cv(label), stopped=f'ran all {done} folds')
            rows.append(row)
        rows.sort(key=lambda row: (row['cv_rmse'] is None, row['cv_rmse'] or 0.0,
                                   -row['folds'], row.get('cv_rmse_partial', 0.0)))
        return rows
