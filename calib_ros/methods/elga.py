# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Error-limited genetic algorithm (ELGA, section 3.2 of the ELGA-RELM paper), SciPy style.

Individuals are bit strings in *multiparameter cascaded binary coding*: each parameter is a
sign bit followed by magnitude bits, most significant first, and the value is
``(-1)**sign * magnitude * resolution``. The default widths (Δa, Δb, Δc, Δd, Δe, Δf, Δg, Δh) =
(7, 6, 8, 6, 7, 7, 7, 7) bits, sign included, make the paper's 55 bits; at 1 mm resolution a
6-bit parameter spans ±31 mm.

The fitness is error limited (Eq. 3): ``J = max(error_limit - RMSE, 0)``, so individuals with
an RMSE at or over the limit can never be selected. Selection is roulette wheel with elitism;
crossover is single point, mutation flips bits. Their probabilities adapt to the fitness
(Eq. 4, 5) until the first optimum is retained (the best fitness of a generation equals that of
the previous one); from then on the *catastrophe* flag fixes them at PC = 0.9 and PM = 0.1 to
escape the local optimum, and the retained elite is kept out of crossover and mutation.

The plain GA variants of the paper's Fig. 5a/5b (fixed PC = 0.9, PM = 0.1, without and with
elitism) are ``strategy='ga'`` and ``strategy='ga-elitist'``.
"""

from calib_ros.errors import ConfigError, ShapeError
from calib_ros.kinematics.transforms import check_joints
import numpy as np
from scipy.optimize import OptimizeResult

#: The paper's bit widths, sign bit included, for Δa, Δb, Δc, Δd, Δe, Δf, Δg, Δh.
PAPER_BIT_WIDTHS = (7, 6, 8, 6, 7, 7, 7, 7)
STRATEGIES = ('elga', 'ga', 'ga-elitist')


class BinaryCoding:
    """Sign-magnitude cascaded binary coding of several parameters."""

    def __init__(self, bit_widths=PAPER_BIT_WIDTHS, resolution=1.0):
        widths = np.asarray(bit_widths, dtype=int)
        if widths.ndim != 1 or widths.size == 0 or np.any(widths < 2) or np.any(widths > 53):
            raise ConfigError(f'bit_widths: expected 2..53 bits per parameter (sign included), '
                              f'got {bit_widths!r}')
        if not resolution > 0:
            raise ConfigError(f'resolution: expected a positive step, got {resolution!r}')
        self.bit_widths = widths
        self.resolution = float(resolution)
        self.n_bits = int(widths.sum())
        starts = np.concatenate([[0], np.cumsum(widths)[:-1]])
        self.sign_bits = starts
        # Magnitude weights: a (n_bits, n_params) matrix so decoding is one matrix product.
        self._weights = np.zeros((self.n_bits, widths.size))
        for j, (start, width) in enumerate(zip(starts, widths)):
            self._weights[start + 1:start + width, j] = 2.0 ** np.arange(width - 2, -1, -1)

    @property
    def max_values(self) -> np.ndarray:
        """Return the largest magnitude each parameter can take."""
        return (2.0 ** (self.bit_widths - 1) - 1) * self.resolution

    def decode(self, bits) -> np.ndarray:
        """Bit strings (M, n_bits) -> parameter values (M, n_params)."""
        bits = np.asarray(bits, dtype=float)
        sign = 1.0 - 2.0 * bits[..., self.sign_bits]
        return sign * (bits @ self._weights) * self.resolution

    def encode(self, values) -> np.ndarray:
        """Parameter values (M, n_params) -> bit strings, rounding to the resolution."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        steps = np.rint(np.abs(values) / self.resolution).astype(np.int64)
        if np.any(steps > 2 ** (self.bit_widths - 1) - 1):
            raise ConfigError(f'encode: values {values!r} exceed the coding range '
                              f'±{self.max_values.tolist()}')
        bits = np.zeros((values.shape[0], self.n_bits), dtype=np.uint8)
        for j, (start, width) in enumerate(zip(self.sign_bits, self.bit_widths)):
            bits[:, start] = values[:, j] < 0
            for b in range(width - 1):
                bits[:, start + 1 + b] = (steps[:, j] >> (width - 2 - b)) & 1
        return bits


def _adaptive(base, fitness, best, worst):
    """Eq. 4/5: ``base * (J_max - J_i) / (J_max - J_min)``; all ``base`` if the spread is 0."""
    spread = best - worst
    if spread <= 0:
        return np.full_like(fitness, base)
    return base * (best - fitness) / spread


def minimize_elga(fun, bit_widths=PAPER_BIT_WIDTHS, resolution=1.0, error_limit=100.0,
                  pop_size=30, maxiter=50, strategy='elga', crossover_rate=0.9,
                  mutation_rate=0.1, rng=None, callback=None) -> OptimizeResult:
    """
    Minimize a vectorized RMSE objective with the error-limited genetic algorithm.

    Parameters
    ----------
    fun : callable
        ``fun(X) -> rmse`` with ``X`` of shape (M, n_params) (decoded values) and a result of
        shape (M,). Called once per generation for the whole population.
    bit_widths : sequence of int
        Bits per parameter, sign bit included.
    resolution : float
        Value of one least-significant bit, in the units of ``fun``'s arguments.
    error_limit : float
        The fitness is ``max(error_limit - RMSE, 0)``, in the units of ``fun``'s result.
    pop_size, maxiter : int
        Population size and number of generations.
    strategy : {'elga', 'ga', 'ga-elitist'}
        ELGA (adaptive + catastrophe, elitist) or the plain GA without / with elitism.
    crossover_rate, mutation_rate : float
        PC and PM: the maxima of the adaptive values and the catastrophe / plain-GA values.
    rng : None, int or numpy.random.Generator
        Seed or generator; the same seed gives the same result, bit for bit.
    callback : callable, optional
        ``callback(generation, best_x, best_rmse)``; returning True stops the search.

    Returns
    -------
    OptimizeResult
        scipy's result, as every solver here returns: ``x``, ``fun`` (its RMSE), ``nit``,
        ``nfev``, ``success``, ``message``, and ELGA's own ``fitness``, ``bits`` and
        ``history``, one entry per generation (the curves of the paper's Fig. 5):
        ``average``, ``optimal`` and ``global_optimal`` fitness, and the ``optimal_rmse``.

    """
    if strategy not in STRATEGIES:
        raise ConfigError(f'strategy: expected one of {STRATEGIES}, got {strategy!r}')
    if not isinstance(pop_size, (int, np.integer)) or pop_size < 2:
        raise ConfigError(f'pop_size: expected an integer >= 2, got {pop_size!r}')
    if not isinstance(maxiter, (int, np.integer)) or maxiter < 1:
        raise ConfigError(f'maxiter: expected an integer >= 1, got {maxiter!r}')
    if not error_limit > 0:
        raise ConfigError(f'error_limit: expected a positive value, got {error_limit!r}')
    for name, rate in (('crossover_rate', crossover_rate), ('mutation_rate', mutation_rate)):
        if not 0.0 <= rate <= 1.0:
            raise ConfigError(f'{name}: expected a probability in [0, 1], got {rate!r}')
    coding = BinaryCoding(bit_widths, resolution)
    rng = np.random.default_rng(rng)
    elitist = strategy != 'ga'
    adaptive = strategy == 'elga'
    n_bits = coding.n_bits

    population = rng.integers(0, 2, size=(pop_size, n_bits), dtype=np.uint8)
    history = {key: np.zeros(maxiter) for key in
               ('average', 'optimal', 'global_optimal', 'optimal_rmse')}
    best_bits, best_rmse, best_fitness = None, np.inf, -np.inf
    catastrophe = False
    previous_optimum = None
    nfev = 0
    nit = 0
    message = f'completed {maxiter} generations'
    for generation in range(maxiter):
        rmse = np.asarray(fun(coding.decode(population)), dtype=float)
        nfev += pop_size
        if rmse.shape != (pop_size,):
            raise ValueError(f'fun returned shape {rmse.shape}, expected ({pop_size},)')
        rmse = np.where(np.isfinite(rmse), rmse, np.inf)
        fitness = np.maximum(error_limit - rmse, 0.0)
        elite = int(np.argmin(rmse))
        if rmse[elite] < best_rmse:
            best_bits = population[elite].copy()
            best_rmse, best_fitness = rmse[elite], fitness[elite]
        history['average'][generation] = fitness.mean()
        history['optimal'][generation] = fitness[elite]
        history['global_optimal'][generation] = best_fitness
        history['optimal_rmse'][generation] = rmse[elite]
        nit = generation + 1
        if callback is not None and callback(generation, coding.decode(best_bits[None])[0],
                                             best_rmse):
            message = f'stopped by the callback after {nit} generations'
            break
        if generation == maxiter - 1:
            break
        # The first optimum is retained once a generation's best equals the previous best.
        if adaptive and not catastrophe and previous_optimum is not None:
            catastrophe = fitness[elite] <= previous_optimum
        previous_optimum = fitness[elite]

        n_children = pop_size - 1 if elitist else pop_size
        parents_idx = _roulette(fitness, 2 * ((n_children + 1) // 2), rng)
        parents = population[parents_idx]
        if adaptive and not catastrophe:
            best, worst = fitness.max(), fitness.min()
            pair_fitness = np.maximum(fitness[parents_idx[0::2]], fitness[parents_idx[1::2]])
            pc = _adaptive(crossover_rate, pair_fitness, best, worst)
            pm = _adaptive(mutation_rate, fitness[parents_idx], best, worst)
        else:
            pc = np.full(parents.shape[0] // 2, crossover_rate)
            pm = np.full(parents.shape[0], mutation_rate)
        children = _single_point_crossover(parents, pc, rng)
        flips = rng.random(children.shape) < pm[:, None]
        children ^= flips.astype(np.uint8)
        children = children[:n_children]
        population = np.vstack([population[elite][None], children]) if elitist else children
    x = coding.decode(best_bits[None])[0]
    return OptimizeResult(x=x, fun=float(best_rmse), fitness=float(best_fitness), nit=nit,
                          nfev=nfev, success=bool(best_fitness > 0), message=message,
                          bits=best_bits, history={k: v[:nit] for k, v in history.items()})


def _roulette(fitness, count, rng):
    """Roulette-wheel selection of ``count`` indices; uniform if every fitness is zero."""
    total = fitness.sum()
    if total <= 0:
        return rng.integers(0, fitness.size, size=count)
    edges = np.cumsum(fitness)
    picks = np.searchsorted(edges, rng.random(count) * edges[-1], side='right')
    return np.minimum(picks, fitness.size - 1)


def _single_point_crossover(parents, pc, rng):
    """Cross consecutive parent pairs at one random point, each pair with probability ``pc``."""
    children = parents.copy()
    n_pairs, n_bits = parents.shape[0] // 2, parents.shape[1]
    cross = rng.random(n_pairs) < pc
    points = rng.integers(1, n_bits, size=n_pairs)
    tail = np.arange(n_bits)[None, :] >= points[:, None]
    swap = tail & cross[:, None]
    first, second = children[0::2], children[1::2]
    children[0::2] = np.where(swap, second, first)
    children[1::2] = np.where(swap, first, second)
    return children


#: The eight parameters the paper identifies (x6, y6, z6 are measured with the tracker).
PAPER_IDENTIFIED = ('a', 'b', 'c', 'd', 'e', 'f', 'g', 'h')


class GeometricObjective:
    """
    Vectorized training RMSE (Eq. 2) of parameter corrections, in metres.

    Because the mast-end position is affine in the parameters, the squared error of a
    correction ``delta`` is the quadratic form ``(r.r - 2 g.delta + delta.H.delta) / n`` with
    ``H = A^T A`` and ``g = A^T r`` precomputed: a whole population costs one small product.
    """

    def __init__(self, kinematics, joints, measured, identified=PAPER_IDENTIFIED, base=None):
        joints = check_joints(joints, kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        if measured.shape != (joints.shape[0], 3):
            raise ShapeError(f'measured: expected shape ({joints.shape[0]}, 3), '
                             f'got {measured.shape}')
        names = list(kinematics.parameter_names)
        unknown = [name for name in identified if name not in names]
        if unknown:
            raise ConfigError(f'identified: unknown parameters {unknown}; known: {names}')
        self.indices = np.array([names.index(name) for name in identified])
        self.base = kinematics.design_parameters if base is None else np.asarray(base, float)
        design, offset = kinematics.position_model(joints)
        residual = (measured - design @ self.base - offset).reshape(-1)
        columns = design[:, :, self.indices].reshape(-1, self.indices.size)
        self.n_samples = joints.shape[0]
        self._rr = float(residual @ residual)
        self._g = columns.T @ residual
        self._h = columns.T @ columns

    def __call__(self, deltas) -> np.ndarray:
        """RMSE (M,) of corrections ``deltas`` (M, k) of the identified parameters."""
        deltas = np.atleast_2d(deltas)
        sse = self._rr - 2.0 * deltas @ self._g + np.einsum('mi,ij,mj->m', deltas, self._h, deltas)
        return np.sqrt(np.maximum(sse, 0.0) / self.n_samples)

    def parameters(self, delta) -> np.ndarray:
        """Return the full parameter vector for a correction of the identified ones."""
        params = self.base.copy()
        params[self.indices] += delta
        return params
