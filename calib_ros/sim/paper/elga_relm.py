# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The experiments of the ELGA-RELM paper, run on the digital twin.

Each function returns plain data (dicts of lists, millimetres and seconds); :mod:`calib_ros.cli`
prints them as the paper's tables. Every experiment is seeded.
"""

import time
import warnings

from calib_ros.kinematics.roof_bolter import JOINT_LIMITS
from calib_ros.methods.adjoint import REGRESSIONS
from calib_ros.methods.elga import GeometricObjective, minimize_elga
from calib_ros.methods.elga_relm import ElgaRelmCalibration
from calib_ros.methods.registry import make_method
from calib_ros.methods.relm import RELMRegressor
from calib_ros.methods.stage_cv import StageMemory
from calib_ros.metrics import error_metrics, MM, rms_maxe
from calib_ros.sim.twin import error_floor, RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.compensation import iii_trajectory, solve_trajectory
import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPRegressor


def _experiment(config: TwinConfig, split=None):
    twin = RoofBolterTwin(config)
    return twin, twin.experiment(split=split)


def table4(config: TwinConfig = None, split=None, auto=False, **method_settings) -> dict:
    """
    Table 4: test errors before, after ELGA, ELGA-RELM, least squares and Method B; the floor.

    ``auto`` adds the row of ``--method auto`` (it cross-validates every method: a minute).
    """
    config = config or TwinConfig()
    twin, experiment = _experiment(config, split)
    train, test = experiment.train, experiment.test
    model = ElgaRelmCalibration(seed=config.seed, **method_settings)
    model.fit(train.readings, train.measured)
    nominal = twin.kinematics.position(test.readings)
    rows = {
        'before': error_metrics((test.measured - nominal) * MM),
        'elga': error_metrics((test.measured - model.predict_geometric(test.readings)) * MM),
        'elga-relm': error_metrics((test.measured - model.predict(test.readings)) * MM),
    }
    # Method B on the same split too (the prismatic boom is a twist like any other).
    others = (*(f'adjoint-{regression}' for regression in REGRESSIONS), 'lm', 'lm-relm',
              *(('auto',) if auto else ()))
    memory = StageMemory()   # lm and lm-relm fit the same least squares, Method B alike
    for name in others:
        other = make_method(name, seed=config.seed, memory=memory).fit(train.readings,
                                                                       train.measured)
        rows[name if name != 'auto' else f'auto ({other.chosen_label_})'] = error_metrics(
            (test.measured - other.predict(test.readings)) * MM)
    rows['floor'] = error_metrics(error_floor(test) * MM)
    reduction = {key: (100.0 * (1 - np.asarray(rows['elga-relm'][key])
                                / np.asarray(rows['before'][key]))).tolist()
                 for key in ('rmse', 'mae', 'maxe')}
    return {'split': experiment.split, 'n_train': len(train.stamps), 'n_test': len(test.stamps),
            'rows': rows, 'reduction_pct': reduction, 'seed': config.seed,
            'identified_mm': ((model.params_ - twin.kinematics.design_parameters)[:8]
                              * MM).tolist(),
            'true_mm': ((twin.true_parameters - twin.kinematics.design_parameters)[:8]
                        * MM).tolist(),
            'elga_training_rmse_mm': model.elga_result_.fun * MM}


def _residual_problem(config, split):
    """Run the twin's experiment and ELGA; return inputs P and residuals E, train and test."""
    twin, experiment = _experiment(config, split)
    train, test = experiment.train, experiment.test
    elga = ElgaRelmCalibration(use_relm=False, seed=config.seed)
    elga.fit(train.readings, train.measured)
    p_train = elga.predict_geometric(train.readings)
    p_test = elga.predict_geometric(test.readings)
    return p_train, train.measured - p_train, p_test, test.measured - p_test


def _timed_fit_predict(estimator, x_train, e_train, x_test, e_test):
    start = time.perf_counter()
    estimator.fit(x_train, e_train)
    fit_s = time.perf_counter() - start
    start = time.perf_counter()
    predicted_test = estimator.predict(x_test)
    predict_s = time.perf_counter() - start
    residual_train = e_train - estimator.predict(x_train)
    residual_test = e_test - predicted_test
    return fit_s, predict_s, error_metrics(residual_train * MM), error_metrics(residual_test * MM)


def table5(config: TwinConfig = None, split=None, nodes=(20, 60, 100, 140, 180),
           repeats=5) -> dict:
    """Table 5: BP (MLPRegressor) vs ELM vs RELM: fit and predict time, train and test RMSE."""
    config = config or TwinConfig()
    x_train, e_train, x_test, e_test = _residual_problem(config, split)
    # The BP network is given standardized inputs too, so the comparison is of learners.
    mean, scale = x_train.mean(axis=0), x_train.std(axis=0)
    rows = []
    for n_hidden in nodes:
        row = {'nodes': n_hidden}
        for name in ('BP', 'ELM', 'RELM'):
            runs = []
            for repeat in range(repeats):
                seed = config.seed * 1000 + repeat
                if name == 'BP':
                    estimator = MLPRegressor(hidden_layer_sizes=(n_hidden,), activation='logistic',
                                             solver='lbfgs', max_iter=2000, random_state=seed)
                    with warnings.catch_warnings():
                        # A fixed iteration budget, as the paper's BP; not converging is allowed.
                        warnings.simplefilter('ignore', ConvergenceWarning)
                        runs.append(_timed_fit_predict(estimator, (x_train - mean) / scale,
                                                       e_train * MM, (x_test - mean) / scale,
                                                       e_test * MM))
                    # MLP was trained in mm for conditioning: bring the metrics back.
                    fit_s, predict_s, train_m, test_m = runs[-1]
                    runs[-1] = (fit_s, predict_s, _scale_metrics(train_m, 1 / MM),
                                _scale_metrics(test_m, 1 / MM))
                else:
                    alpha = 0.0 if name == 'ELM' else 1.0
                    estimator = RELMRegressor(n_hidden, alpha=alpha, random_state=seed)
                    runs.append(_timed_fit_predict(estimator, x_train, e_train, x_test, e_test))
            row[name] = {'fit_s': float(np.mean([r[0] for r in runs])),
                         'predict_s': float(np.mean([r[1] for r in runs])),
                         'train_rmse': float(np.mean([r[2]['rmse_total'] for r in runs])),
                         'test_rmse': float(np.mean([r[3]['rmse_total'] for r in runs]))}
        rows.append(row)
    return {'repeats': repeats, 'rows': rows}


def _scale_metrics(metrics, factor):
    return {key: _scale_metrics(value, factor) if isinstance(value, dict)
            else (np.asarray(value) * factor).tolist() for key, value in metrics.items()}


def table3(config: TwinConfig = None, split=None, nodes=(50, 100, 150, 200, 250, 300),
           repeats=30) -> dict:
    """
    Table 3: how often the network overfits, without (ELM) and with (RELM) regularization.

    A run *overfits* when its compensation makes the held-out test RMSE worse than the ELGA
    model alone: the network learned the training samples, not the arm.
    """
    config = config or TwinConfig()
    x_train, e_train, x_test, e_test = _residual_problem(config, split)
    baseline = error_metrics(e_test)['rmse_total']
    rows = []
    for n_hidden in nodes:
        counts = {}
        for name, alpha in (('no_regularization', 0.0), ('regularization', 1.0)):
            overfit = 0
            for repeat in range(repeats):
                relm = RELMRegressor(n_hidden, alpha=alpha,
                                     random_state=config.seed * 1000 + repeat)
                relm.fit(x_train, e_train)
                test_rmse = error_metrics(e_test - relm.predict(x_test))['rmse_total']
                overfit += int(test_rmse > baseline)
            counts[name] = overfit
        rows.append({'nodes': n_hidden, **counts})
    return {'repeats': repeats, 'baseline_test_rmse': baseline * MM, 'rows': rows}


def figure7(config: TwinConfig = None, split=None, nodes=tuple(range(10, 201, 10)),
            repeats=20) -> dict:
    """Fig. 7: RMS_MAXE (Eq. 13, test set) and fit time against the number of hidden nodes."""
    config = config or TwinConfig()
    x_train, e_train, x_test, e_test = _residual_problem(config, split)
    rows = []
    for n_hidden in nodes:
        maxes, times = [], []
        for repeat in range(repeats):
            relm = RELMRegressor(n_hidden, random_state=config.seed * 1000 + repeat)
            fit_s, _, _, test_m = _timed_fit_predict(relm, x_train, e_train, x_test, e_test)
            maxes.append(test_m['maxe'])
            times.append(fit_s)
        rows.append({'nodes': n_hidden, 'rms_maxe': rms_maxe(np.mean(maxes, axis=0)),
                     'fit_s': float(np.mean(times))})
    return {'repeats': repeats, 'rows': rows}


def table2(config: TwinConfig = None, split=None, repeats=20) -> dict:
    """Table 2: activation functions (140 nodes): fit time, train and test RMSE."""
    config = config or TwinConfig()
    x_train, e_train, x_test, e_test = _residual_problem(config, split)
    variants = (('Gaussian (0,1)', 'gaussian', 0.0), ('Gaussian (2,1)', 'gaussian', 2.0),
                ('Radial basis', 'rbf', 0.0), ('Tanh', 'tanh', 0.0), ('Sigmoid', 'sigmoid', 0.0))
    rows = []
    for label, activation, mean in variants:
        runs = [_timed_fit_predict(
            RELMRegressor(140, activation=activation, gaussian_mean=mean,
                          random_state=config.seed * 1000 + repeat),
            x_train, e_train, x_test, e_test) for repeat in range(repeats)]
        rows.append({'activation': label,
                     'fit_s': float(np.mean([r[0] for r in runs])),
                     'train_rmse': float(np.mean([r[2]['rmse_total'] for r in runs])),
                     'train_rmse_axes': np.mean([r[2]['rmse'] for r in runs], axis=0).tolist(),
                     'test_rmse': float(np.mean([r[3]['rmse_total'] for r in runs]))})
    return {'repeats': repeats, 'rows': rows}


def figure5(config: TwinConfig = None, split=None, repeats=30,
            variants=(('GA, no elitism', 'ga', 30), ('GA, elitism', 'ga-elitist', 30),
                      ('ELGA', 'elga', 30), ('ELGA', 'elga', 1000))) -> dict:
    """Fig. 5: GA variants and population sizes: final fitness (mm), its spread, and time."""
    config = config or TwinConfig()
    twin, experiment = _experiment(config, split)
    train = experiment.train
    objective = GeometricObjective(twin.kinematics, train.readings, train.measured)
    rows = []
    for label, strategy, pop_size in variants:
        finals, times, curves = [], [], []
        for repeat in range(repeats):
            start = time.perf_counter()
            result = minimize_elga(objective, resolution=1e-3, error_limit=0.1,
                                   pop_size=pop_size, maxiter=50, strategy=strategy,
                                   rng=config.seed * 1000 + repeat)
            times.append(time.perf_counter() - start)
            finals.append(result.history['optimal'][-1] * MM)
            curves.append(result.history)
        median_run = curves[int(np.argsort(finals)[len(finals) // 2])]
        rows.append({'variant': label, 'pop_size': pop_size,
                     'final_fitness_mean': float(np.mean(finals)),
                     'final_fitness_best': float(np.max(finals)),
                     'final_fitness_worst': float(np.min(finals)),
                     'time_s': float(np.mean(times)),
                     'median_run': {key: (np.asarray(value) * MM).tolist()
                                    for key, value in median_run.items()}})
    return {'repeats': repeats, 'rows': rows}


def table6(config: TwinConfig = None, methods=('elga-relm', 'lm-relm')) -> dict:
    """
    Table 6: the "III" trajectory commanded with and without target pre-compensation.

    Each model is fitted on the protocol's training samples; its joint commands for the 100
    targets are found by damped least squares on that model (the nominal commands on the
    design model), and the twin says where the mast end truly goes, backlash included (each
    joint sits on the side it last moved towards). Errors are true minus target, mm.
    """
    config = config or TwinConfig()
    twin, experiment = _experiment(config, 'pose')
    train = experiment.train
    workspace = np.asarray(config.workspace, dtype=float)
    start = workspace.mean(axis=1)
    targets = iii_trajectory(twin.kinematics.position(start[None])[0])
    predictors = {'nominal': twin.kinematics.position}
    memory = StageMemory()
    for name in methods:
        model = make_method(name, seed=config.seed, memory=memory).fit(train.readings,
                                                                       train.measured)
        predictors[name] = model.predict
    rows = {}
    for name, predict in predictors.items():
        commands = solve_trajectory(predict, targets, start, JOINT_LIMITS)
        moves = np.diff(np.vstack([start, commands]), axis=0)
        approach = np.sign(moves)
        truth = twin.mast_end(twin.actual_from_readings(commands), approach)
        rows[name] = error_metrics((truth - targets) * MM)
    return {'n_targets': len(targets), 'seed': config.seed, 'units': 'mm', 'rows': rows}


def residual_value(configs: dict, seeds=(0, 1, 2), methods=('lm', 'lm-relm', 'elga-relm')):
    """
    Whether the residual stage helps: test RMSE total (mm) per twin, seed and method.

    ``configs`` maps a label to a TwinConfig; every run holds out whole poses.
    """
    rows = []
    for label, config in configs.items():
        for seed in seeds:
            seeded = TwinConfig.from_mapping({**vars(config), 'seed': seed, 'split': 'pose'})
            twin, experiment = _experiment(seeded, 'pose')
            train, test = experiment.train, experiment.test
            row = {'twin': label, 'seed': seed,
                   'floor': error_metrics(error_floor(test) * MM)['rmse_total']}
            memory = StageMemory()
            for name in methods:
                model = make_method(name, seed=seed, memory=memory).fit(train.readings,
                                                                        train.measured)
                row[name] = error_metrics((test.measured - model.predict(test.readings))
                                          * MM)['rmse_total']
            rows.append(row)
    return {'methods': list(methods), 'rows': rows, 'units': 'mm', 'split': 'pose'}
