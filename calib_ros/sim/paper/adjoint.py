# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The Adjoint paper's experiments on the iiwa twin: Table 2 and Table 3 (distance errors, mm).

The tracker readings are in the tracker's frame, so every model fits the base-from-tracker
transform and the target offset on its training poses (the paper aligned the tracker by SVD);
"measured" is that rigid fit alone, as in the paper's first column.
"""

from calib_ros.methods.adjoint import AdjointCalibration, REGRESSIONS
from calib_ros.methods.stage_cv import StageMemory
from calib_ros.metrics import MM
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
import numpy as np

TRAINING_SIZES = tuple(range(35, 96, 10))


def paper_twin_config(seed=0) -> ArmTwinConfig:
    """Return the iiwa twin of the paper's experiments: a tracker and a target of its own."""
    return ArmTwinConfig(seed=seed, tracker_rotation=(0.02, -0.03, 1.2),
                         tracker_translation=(2.5, -1.0, 0.3), tool_offset=(0.0, 0.0, 0.035))


def _stats(distance_mm) -> dict:
    return {'mean': float(np.mean(distance_mm)), 'std': float(np.std(distance_mm)),
            'max': float(np.max(distance_mm))}


def _distance_mm(predicted, measured) -> np.ndarray:
    return np.linalg.norm(predicted - measured, axis=1) * MM


def _fit(arm, regression, joints, measured, seed, **settings):
    return AdjointCalibration(arm, regression=regression, estimate_base=True, estimate_tool=True,
                              seed=seed, **settings).fit(joints, measured)


def table2(config: ArmTwinConfig = None, n_train=60, regressions=REGRESSIONS) -> dict:
    """
    Table 2: distance errors on the test poses before and after each regression model.

    Also reported: the identified constant errors alone ('constant'), and Elastic Net as the
    paper runs it, without the constant stage ('elasticnet, paper stages'). ``distances``
    holds every test distance (mm) for the histograms of Fig. 2-4.
    """
    config = config or ArmTwinConfig()
    twin = ArmTwin(config)
    joints, measured = twin.experiment()
    order = np.random.default_rng(config.seed).permutation(len(joints))
    train, test = order[:n_train], order[n_train:]
    distances = {}
    memory = StageMemory()   # the regressions' constant errors are the same fit
    for regression in regressions:
        model = _fit(twin.nominal, regression, joints[train], measured[train], config.seed,
                     memory=memory)
        if not distances:
            # Stage 1 alone (the rigid fit) and stages 1-2 are the same for every regression.
            distances['measured'] = _distance_mm(model.predict_nominal(joints[test]),
                                                 measured[test])
            distances['constant'] = _distance_mm(model.predict_geometric(joints[test]),
                                                 measured[test])
        distances[regression] = _distance_mm(model.predict(joints[test]), measured[test])
    paper = _fit(twin.nominal, regressions[-1], joints[train], measured[train], config.seed,
                 identify_constant=False)
    distances[f'{regressions[-1]}, paper stages'] = _distance_mm(paper.predict(joints[test]),
                                                                 measured[test])
    rows = {name: _stats(values) for name, values in distances.items()}
    reduction = {name: 100.0 * (1.0 - row['mean'] / rows['measured']['mean'])
                 for name, row in rows.items() if name != 'measured'}
    return {'n_train': len(train), 'n_test': len(test), 'seed': config.seed, 'units': 'mm',
            'rows': rows, 'reduction_pct_mean': reduction,
            'distances': {name: values.tolist() for name, values in distances.items()}}


def table3(config: ArmTwinConfig = None, sizes=TRAINING_SIZES, repeats=1, folds=5,
           regressions=REGRESSIONS) -> dict:
    """
    Table 3: distance errors against the training-set size, by k-fold CV repeated.

    In each repetition the poses are split into ``folds`` folds; each fold in turn is the test
    set and ``size`` poses drawn from the others train, so that every pose is tested once.
    """
    config = config or ArmTwinConfig()
    twin = ArmTwin(config)
    joints, measured = twin.experiment()
    rng = np.random.default_rng(config.seed)
    errors = {(size, name): [] for size in sizes for name in regressions}
    for repeat in range(repeats):
        assignment = rng.permutation(len(joints)) % folds
        for fold in range(folds):
            test = np.flatnonzero(assignment == fold)
            pool = np.flatnonzero(assignment != fold)
            for size in sizes:
                train = rng.choice(pool, size, replace=False)
                memory = StageMemory()   # the regressions' constant errors are the same fit
                for name in regressions:
                    model = _fit(twin.nominal, name, joints[train], measured[train],
                                 config.seed + repeat, memory=memory)
                    errors[(size, name)].append(_distance_mm(model.predict(joints[test]),
                                                             measured[test]))
    rows = [{'size': size, **{name: _stats(np.concatenate(errors[(size, name)]))
                              for name in regressions}} for size in sizes]
    return {'repeats': repeats, 'folds': folds, 'seed': config.seed, 'units': 'mm',
            'rows': rows}
