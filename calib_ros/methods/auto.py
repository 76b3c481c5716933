# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Method ``auto``: every applicable method, ranked by pose-disjoint cross-validation.

The candidates race through the folds together, a clearly worse one stops early, and the
best is fitted on all the training samples.
"""

from contextlib import contextmanager
import multiprocessing
import os

from calib_ros.errors import CalibrationError, CalibRosError, ConfigError
from calib_ros.methods.arm_forms import robot_of
from calib_ros.methods.catalog import single_methods
from calib_ros.methods.contract import CalibrationModel, NotFittedError
from calib_ros.methods.race import Race
from calib_ros.methods.selection import (
    extrapolation_folds, held_out_by_pose, pose_folds, POSE_TOLERANCE, vetoes)
from calib_ros.methods.spec import MethodSpec, PLACING_SETTINGS, Setting
from calib_ros.methods.stage_cv import StageMemory
from calib_ros.metrics import MM
import numpy as np
from sklearn.base import BaseEstimator, clone


#: How many folds the race runs before it first drops a candidate (before, too few folds for
#: a paired test over them).
FIRST_DROP = 3


def race_candidates(robot=None) -> list:
    """
    Return auto's default candidates for ``robot``: every applicable method's race entries.

    Each is a ``(label, estimator)`` pair, as scikit-learn's ensembles name theirs: the
    method so configured, unfitted, and its label (``lm-relm:cv_folds=3``). In the order of
    the entries (:class:`~calib_ros.methods.spec.RaceEntry`): ties go to the earlier one,
    the fast ones come first, the rigid fit first of all, since nothing is chosen that does
    not beat it. The inner CVs that choose a residual stage or a penalty use fewer folds
    than the methods alone: the outer CV judges each configuration whole.
    """
    robot = robot_of(robot)
    entries = sorted(((entry.order, name, spec, entry) for name, spec in single_methods().items()
                      for entry in spec.race), key=lambda item: item[0])
    candidates = []
    for _, name, spec, entry in entries:
        try:
            estimator = spec.make(robot, **dict(entry.settings))
        except ConfigError:
            continue   # Method A on another arm
        candidates.append((entry.label(name), estimator))
    return candidates


def _ranking_entry(row) -> str:
    """Return one candidate of the ranking as text: its CV RMSE (mm) and why it stopped."""
    cv = row['cv_rmse'] if row['cv_rmse'] is not None else row.get('cv_rmse_partial')
    figure = f'{cv * MM:.3f} mm on {row["folds"]} folds' if cv is not None else 'no CV'
    if row.get('extrapolation_rmse') is not None:
        figure += f', {row["extrapolation_rmse"] * MM:.3f} mm beyond the trained ranges'
    return f'  {row["method"]}: {figure}; {row["stopped"]}'


def _why(error) -> str:
    """Return why a candidate failed: a CalibRosError's message, else the exception's too."""
    return str(error) if isinstance(error, CalibRosError) else \
        f'{type(error).__name__}: {error}'


def _fold_error(auto, estimator, memory, joints, measured, sessions, train, test) -> tuple:
    """
    Fit one of ``auto``'s candidates on one fold; return (squared errors (n_test,), None).

    A candidate that cannot be fitted on the fold returns (None, why): a CalibRosError's
    message, or the type and text of any other exception, so that one candidate's failure
    takes only that candidate out of the ranking.
    """
    try:
        predicted = auto._configured(estimator, auto.seed_, memory).fit(
            joints[train], measured[train], None if sessions is None else sessions[train]
        ).predict(joints[test])
    except Exception as err:  # noqa: B902 - any failure of a candidate ranks it out, said why
        return None, _why(err)
    if not np.all(np.isfinite(predicted)):
        return None, 'it predicted non-finite points'
    return np.sum((predicted - measured[test]) ** 2, axis=1), None


def _fold_errors(job) -> list:
    """
    Fit ``auto``'s candidates ``estimators`` on one fold; return each one's :func:`_fold_error`.

    In one process, so that the candidates share the stages they have in common (their
    :class:`~calib_ros.methods.stage_cv.StageMemory`): split over processes, each would fit
    them again.
    """
    auto, estimators, memory, joints, measured, sessions, train, test = job
    return [_fold_error(auto, estimator, memory, joints, measured, sessions, train, test)
            for estimator in estimators]


def _runs(items, pieces) -> list:
    """Return ``items`` in at most ``pieces`` consecutive runs of sizes within one."""
    bounds = np.linspace(0, len(items), min(pieces, len(items)) + 1).round().astype(int)
    return [items[start:end] for start, end in zip(bounds[:-1], bounds[1:])]


@contextmanager
def _fold_pool(n_jobs):
    """
    Yield ``run(function, jobs)``: in this process, or in ``n_jobs`` forked ones.

    Forked, not spawned: the children need this process's imports and data, and starting
    fresh interpreters would cost seconds. Only for a process without other threads that a
    fork could leave in a bad state (the CLI, the calibrator's worker), so never by default.
    """
    if n_jobs == 1:
        yield lambda function, jobs: [function(job) for job in jobs]
        return
    with multiprocessing.get_context('fork').Pool(n_jobs) as pool:
        yield lambda function, jobs: pool.map(function, jobs, chunksize=1)


class AutoCalibration(BaseEstimator):
    """
    Method ``auto``: every applicable method, ranked by pose-disjoint cross-validation.

    The training samples are grouped by pose and split by :class:`~sklearn.model_selection.
    GroupKFold`, so a method is scored on poses it never saw. The best is fitted on all the
    training samples and is what this object predicts with and saves (its own method name);
    ``ranking_`` lists every candidate's CV RMSE (m), by its label.

    ``candidates``: None for :func:`race_candidates`, or a sequence of method names (each
    with its defaults) and ``(label, estimator)`` pairs (``('lm-relm:cv_folds=3',
    make_method('lm-relm', robot, cv_folds=3))``), as scikit-learn's ensembles take theirs.
    Each fold fits a clone, its seed, frames and memory set as auto's (:meth:`_configured`).

    The candidates race through the folds together (:class:`~calib_ros.methods.race.Race`):
    after the third fold and each one after it but the last, a candidate clearly worse than
    the leader on the folds so far (a paired test over the folds, and
    :data:`~calib_ros.methods.race.RACE_MARGIN`) is stopped; its row gives
    ``cv_rmse_partial`` over its ``folds``. The choice is by the whole CV among the
    candidates that ran every fold, and a stopped candidate that is better than the choice
    on the folds they share (or on its folds than the choice on all) runs the rest of its
    folds, until none is. A candidate that
    fails a fold, by any exception, is out (its ``error``); each row says in ``stopped``
    why it has the folds it has. With ``n_jobs`` > 1 the fits run in that many forked
    processes (the same ranking; for a process with no other threads, such as the command
    line): the folds that need no decision of the race between them (the first
    :data:`FIRST_DROP`, and a resumed candidate's) a fold a process, the candidates of a fold
    alone split over the processes. The candidates share ``memory`` (a
    :class:`~calib_ros.methods.stage_cv.StageMemory`; None: one for each fit): on a fold, lm
    and lm-relm fit the same least squares, and Method B the constant errors of lm.
    """

    def __init__(self, robot=None, candidates=None, cv_folds=5,
                 pose_tolerance=POSE_TOLERANCE, estimate_base=False, estimate_tool=False,
                 n_jobs=1, seed=None, memory=None):
        # As given (scikit-learn's convention): fit checks them.
        self.robot = robot
        self.memory = memory
        self.n_jobs = n_jobs
        # Measurements in the tracker's frame: only the methods that fit the frame apply.
        self.estimate_base = estimate_base
        self.estimate_tool = estimate_tool
        self.candidates = candidates   # None: race_candidates(robot) when fitted
        self.cv_folds = cv_folds
        self.pose_tolerance = pose_tolerance
        self.seed = seed
        self._fitted = False   # chosen_ and the rest are there once fit() has chosen

    def _candidates(self) -> dict:
        """
        Return {label: unfitted estimator} of the candidates that apply, in racing order.

        ConfigError for a name that is not a registered method, a pair that is not
        (label, a registered method's estimator), or a label given twice. A method named
        that does not apply to the robot (Method A on another arm), or that cannot place
        the frames where the measurements need it, is left out.
        """
        if not isinstance(self.n_jobs, int) or self.n_jobs < 1:
            raise ConfigError(f'n_jobs: expected an int >= 1, got {self.n_jobs!r}')
        methods, robot = single_methods(), robot_of(self.robot)
        if self.candidates is None:
            given = race_candidates(robot)
        else:
            given = []
            for item in self.candidates:
                if isinstance(item, str) and item in methods:
                    try:
                        given.append((item, methods[item].make(robot)))
                    except ConfigError:
                        continue   # Method A on another arm
                elif isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str) \
                        and isinstance(item[1], CalibrationModel) and item[1].method in methods:
                    given.append(item)
                else:
                    raise ConfigError(f'candidates: {item!r} is neither a method nor a (label, '
                                      f'estimator) pair of one; methods: {sorted(methods)}')
        labels = [label for label, _ in given]
        if len(set(labels)) < len(labels):
            raise ConfigError(f'candidates: a label given twice in {labels}')
        placing = self.estimate_base or self.estimate_tool
        # ELGA's model has neither the tracker frame nor all of the tool.
        candidates = {label: estimator for label, estimator in given
                      if not placing or methods[estimator.method].places_frames}
        if not candidates:
            raise ConfigError(f'candidates: none of {labels} applies to this robot and frame')
        return candidates

    def _configured(self, estimator, seed, memory):
        """
        Return a clone of the candidate ``estimator`` with the fit's settings, unfitted.

        Those of its constructor's arguments that it takes, as scikit-learn's ensembles set
        their members' ``random_state``: ``seed``, the fit's; the frames, as auto's own
        ``estimate_base`` and ``estimate_tool`` place them (the roof bolter's least squares
        has no ``estimate_tool``: it always fits the target's offset); ``memory``, the fit's
        StageMemory, for those that fit stages.
        """
        settings = {'seed': seed, 'estimate_base': self.estimate_base,
                    'estimate_tool': self.estimate_tool, 'memory': memory}
        taken = estimator.get_params(deep=False)
        return clone(estimator).set_params(
            **{name: value for name, value in settings.items() if name in taken})

    @property
    def method(self) -> str:
        """Return the chosen method's name once fitted, else 'auto'."""
        return self.chosen_.method if self._fitted else 'auto'

    @property
    def kinematics(self):
        """Return the chosen method's robot once fitted, else the robot's nominal model."""
        if self._fitted:
            return self.chosen_.kinematics
        return next(iter(self._candidates().values())).kinematics

    def fit(self, joints, measured, sessions=None) -> 'AutoCalibration':
        """
        Rank the candidates by CV, fit the best on everything; return ``self``.

        ``sessions`` (N,) labels the samples' sessions: the extrapolation folds then hold each
        session out too, and the candidates' own gates do.
        """
        joints = np.asarray(joints, dtype=float)
        measured = np.asarray(measured, dtype=float)
        sessions = None if sessions is None else np.asarray(sessions)
        # The constructor's seed stays as given (scikit-learn's random_state): the seed
        # the fit used, drawn where none was given, is seed_ (and in the model file).
        self.seed_ = self.seed if self.seed is not None else \
            int(np.random.SeedSequence().generate_state(1)[0])
        folds = pose_folds(joints, self.cv_folds, tolerance=self.pose_tolerance, fewer=True)
        if not folds:
            raise CalibrationError('auto needs samples at 2 or more poses to cross-validate')
        candidates = self._candidates()
        race = Race(list(candidates), [len(test) for _, test in folds])
        memory = StageMemory() if self.memory is None else self.memory
        processes = min(self.n_jobs, max(len(folds), len(candidates)))   # more would idle
        with _fold_pool(processes) as pool:
            def run(batch):
                """Fit each (fold, candidates) of ``batch``; record the results in order."""
                # A fold a job where there are folds enough for the processes; else a fold's
                # candidates are split in runs of the candidates' order (which keeps those
                # that share stages together).
                pieces = max(1, processes // len(batch))
                parts = [(fold, part) for fold, names in batch for part in _runs(names, pieces)]
                jobs = [(self, [candidates[label] for label in names], memory, joints,
                         measured, sessions, *folds[fold]) for fold, names in parts]
                for (fold, names), results in zip(parts, pool(_fold_errors, jobs)):
                    for label, result in zip(names, results):
                        # Out once it failed a fold: its later folds of the batch do not count.
                        if race.needs(label, fold):
                            race.record(label, fold, *result)

            # No candidate leaves the race before FIRST_DROP folds: those folds are
            # independent, and run together. Then a fold at a time, each after the race
            # has dropped the clearly worse on the folds before it.
            free = min(FIRST_DROP, len(folds))
            run([(fold, race.running()) for fold in range(free)])
            for fold in range(free, len(folds)):
                race.drop_the_clearly_worse(fold)
                run([(fold, race.running())])
            # A candidate dropped early that is better than the choice on the folds they
            # share runs the rest of its folds, and the choice is made again.
            while (resumed := race.resumable()):
                run([(fold, pending) for fold in range(len(folds))
                     if (pending := [label for label in resumed if race.needs(label, fold)])])
            self.ranking_ = race.ranking()
            self._judge_beyond_range(pool, candidates, joints, measured, sessions, memory)
        self._fitted, self.chosen_, self.chosen_label_ = False, None, None
        failures = {}
        for row in self.ranking_:
            if row['cv_rmse'] is None or row.get('vetoed'):
                continue
            try:
                # A memory of its own: the model keeps its constructor's, and should not
                # keep every fold's stages alive.
                candidate = self._configured(candidates[row['method']], self.seed_, None)
                self.chosen_ = candidate.fit(joints, measured, sessions)
            except Exception as err:  # noqa: B902 - the next candidate is tried, said why
                failures[row['method']] = _why(err)
                continue
            self.chosen_label_ = row['method']
            break
        if self.chosen_ is None:
            raise CalibrationError('auto: no candidate could be fitted: ' + '; '.join(
                f'{row["method"]}: {row["stopped"]}' for row in self.ranking_) + ''.join(
                f'; {label} on all the samples: {why}' for label, why in failures.items()))
        for row in self.ranking_:
            if row['method'] in failures:
                row['stopped'] += f'; failed on all the samples: {failures[row["method"]]}'
        scored = [row for row in self.ranking_ if row['cv_rmse'] is not None]
        self._fitted = True
        self.note_ = None
        if self.chosen_.method == 'rigid' and len(scored) > 1:
            self.note_ = ('the candidates that beat the rigid fit in pose-disjoint CV were '
                          'clearly worse beyond the trained ranges: auto returns the rigid fit'
                          if any(row.get('vetoed') for row in scored) else
                          'no candidate beat the rigid fit in pose-disjoint CV: auto returns '
                          'the rigid fit')
        return self

    def _judge_beyond_range(self, pool, candidates, joints, measured, sessions, memory):
        """
        Veto the candidates clearly worse beyond the trained ranges than the best geometric.

        The geometric candidates (``geometric`` in their specs) and then the others, best of
        the ranking first, are fitted on each extrapolation fold
        (:func:`~calib_ros.methods.selection.extrapolation_folds`) until one is not vetoed
        (:func:`~calib_ros.methods.selection.vetoes`): that one is the choice, and the rows
        below it are not judged. A row judged gets ``extrapolation_rmse`` (m), and
        ``vetoed`` with the reason where it was.
        """
        folds = extrapolation_folds(joints, sessions)
        scored = [row for row in self.ranking_ if row['cv_rmse'] is not None]
        if not folds or not scored:
            return
        order = [row['method'] for row in scored]
        methods = single_methods()
        geometric = [label for label in order if methods[candidates[label].method].geometric]
        n_tested = sum(len(test) for _, test in folds)
        figures = {}

        def judge(labels):
            jobs = [(self, [candidates[label] for label in labels], memory, joints, measured,
                     sessions, *fold) for fold in folds]
            by_fold = pool(_fold_errors, jobs)
            for index, label in enumerate(labels):
                results = [results[index] for results in by_fold]
                if any(squared is None for squared, _ in results):
                    figures[label] = None   # a fold too small for it: it cannot be judged
                    continue
                errors = held_out_by_pose([squared for squared, _ in results], joints, folds)
                figures[label] = (float(np.sqrt(np.sum(errors) / n_tested)), errors)

        judge(geometric + [label for label in order[:1] if label not in geometric])
        for row in scored:
            if row['method'] not in figures:
                judge([row['method']])
            vetoed = vetoes(figures, geometric, order).get(row['method'])
            if vetoed is None:
                break
            row['vetoed'] = vetoed
            row['stopped'] += f'; vetoed: {vetoed}'
        for row in scored:   # every figure measured, the geometric candidates' too
            if figures.get(row['method']) is not None:
                row['extrapolation_rmse'] = figures[row['method']][0]

    def beyond_range_rmse(self):
        """Return the RMS distance (m) its choice was measured at beyond the ranges, or None."""
        rows = [row for row in self.ranking_ if row['method'] == self.chosen_label_]
        return rows[0].get('extrapolation_rmse') if rows else None

    def _chosen(self):
        if not self._fitted:
            raise NotFittedError('auto: not fitted; call fit() first')
        return self.chosen_

    def predict(self, joints) -> np.ndarray:
        """Return the chosen method's calibrated positions."""
        return self._chosen().predict(joints)

    def predict_geometric(self, joints) -> np.ndarray:
        """Return the chosen method's geometric positions."""
        return self._chosen().predict_geometric(joints)

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the nominal positions."""
        return self._chosen().predict_nominal(joints)

    def summary_lines(self, warnings=True) -> list:
        """Return the ranking (mm), the choice, and the chosen method's own lines."""
        chosen = self._chosen()
        lines = ['auto: pose-disjoint CV RMSE of each method, best first (and beyond the '
                 'trained ranges, range-disjoint CV, where judged):',
                 *(_ranking_entry(row) for row in self.ranking_),
                 f'auto: chosen {self.chosen_label_}']
        if self.note_:
            lines.append(f'auto: {self.note_}')
        return lines + chosen.summary_lines(warnings)

    def to_dict(self) -> dict:
        """Return the chosen method's state with the ranking that chose it."""
        return {**self.chosen_.to_dict(), 'auto_ranking': self.ranking_,
                'auto_note': self.note_}


AUTO_JOBS = Setting('auto_jobs', 1, "processes that fit auto's folds, a fold's candidates in "
                    'one (on the machine, more than 1 takes cores from the sensor path while '
                    'it runs).', '--jobs', 'n_jobs', low=1, high=64,
                    cli_default=lambda: os.cpu_count() or 1)


def _make(robot=None, **arguments) -> AutoCalibration:
    return AutoCalibration(robot, **arguments)


#: Method ``auto``; its model files are those of the method it chose.
SPEC = MethodSpec('auto', _make, None, settings=(*PLACING_SETTINGS, AUTO_JOBS),
                  places_frames=True, shares_stages=True)
