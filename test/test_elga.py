# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""ELGA: the coding, the error-limited fitness, the strategies, reproducibility."""

from calib_ros.errors import ConfigError
from calib_ros.methods.elga import BinaryCoding, minimize_elga, PAPER_BIT_WIDTHS
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest


def test_paper_coding_has_55_bits_and_its_ranges():
    coding = BinaryCoding(PAPER_BIT_WIDTHS, resolution=1.0)
    assert coding.n_bits == 55
    # 7 bits with sign: +-63 mm; 6 bits: +-31 mm (the paper's Δd = 31); 8 bits: +-127 mm.
    assert_allclose(coding.max_values, [63, 31, 127, 31, 63, 63, 63, 63])


def test_encode_decode_round_trip():
    coding = BinaryCoding(PAPER_BIT_WIDTHS, resolution=1e-3)
    values = np.array([[0.052, -0.008, -0.058, 0.031, 0.015, 0.016, 0.049, -0.002]])
    bits = coding.encode(values)
    assert bits.shape == (1, 55)
    assert_allclose(coding.decode(bits), values, atol=1e-15)
    # Sign-magnitude, most significant bit first: +31 in 6 bits is 0 11111.
    assert_array_equal(bits[0, 7:13], [1, 0, 1, 0, 0, 0])  # Δb = -8: sign 1, 01000
    assert_array_equal(bits[0, 21:27], [0, 1, 1, 1, 1, 1])
    with pytest.raises(ConfigError, match='exceed the coding range'):
        coding.encode([[0.1, 0, 0, 0, 0, 0, 0, 0]])


def _sphere(target):
    def rmse(x):
        return np.sqrt(np.mean((x - target) ** 2, axis=1))
    return rmse


TARGET = np.array([52.0, -8.0, -58.0, 31.0, 15.0, 16.0, 49.0, -2.0])


def test_elga_approaches_a_known_optimum():
    result = minimize_elga(_sphere(TARGET), pop_size=100, maxiter=200, rng=0)
    first_generation_best = result.history['optimal_rmse'][0]
    assert result.fun < 0.4 * first_generation_best, (result.fun, first_generation_best)
    assert result.fitness == pytest.approx(100.0 - result.fun)
    assert result.nfev == 100 * 200 and result.nit == 200 and result.success


def test_fitness_is_error_limited():
    # Every individual is worse than the limit: every fitness is 0, nothing is selectable.
    result = minimize_elga(lambda x: np.full(len(x), 150.0), maxiter=3, rng=1)
    assert_allclose(result.history['average'], 0.0)
    assert not result.success


@pytest.mark.parametrize('strategy', ['elga', 'ga-elitist'])
def test_elitism_keeps_the_optimum(strategy):
    result = minimize_elga(_sphere(TARGET), strategy=strategy, rng=2)
    optimal = result.history['optimal']
    assert np.all(np.diff(optimal) >= 0), optimal
    assert_allclose(result.history['global_optimal'], optimal)


def test_plain_ga_without_elitism_can_lose_its_optimum():
    lost = 0
    for seed in range(5):
        optimal = minimize_elga(_sphere(TARGET), strategy='ga', rng=seed).history['optimal']
        lost += np.any(np.diff(optimal) < 0)
    assert lost > 0
    history = minimize_elga(_sphere(TARGET), strategy='ga', rng=0).history
    assert np.all(history['global_optimal'] >= history['optimal'])
    assert np.all(np.diff(history['global_optimal']) >= 0)


def test_elga_beats_plain_ga_on_average():
    elga = np.mean([minimize_elga(_sphere(TARGET), rng=s).fun for s in range(10)])
    plain = np.mean([minimize_elga(_sphere(TARGET), strategy='ga', rng=s).fun
                     for s in range(10)])
    assert elga < plain


def test_same_seed_same_result_bit_for_bit():
    first = minimize_elga(_sphere(TARGET), rng=42)
    second = minimize_elga(_sphere(TARGET), rng=42)
    assert_array_equal(first.bits, second.bits)
    for key in first.history:
        assert_array_equal(first.history[key], second.history[key])
    assert minimize_elga(_sphere(TARGET), rng=43).fun != first.fun or not np.array_equal(
        minimize_elga(_sphere(TARGET), rng=43).bits, first.bits)


def test_callback_can_stop_the_search():
    calls = []

    def stop_at_five(generation, best_x, best_rmse):
        calls.append((generation, best_rmse))
        return generation == 4

    result = minimize_elga(_sphere(TARGET), callback=stop_at_five, rng=0)
    assert result.nit == 5 and len(calls) == 5
    assert 'stopped by the callback' in result.message


@pytest.mark.parametrize('kwargs, message', [
    ({'strategy': 'de'}, 'strategy: expected one of'),
    ({'pop_size': 1}, 'pop_size: expected an integer >= 2'),
    ({'maxiter': 0}, 'maxiter: expected an integer >= 1'),
    ({'error_limit': 0.0}, 'error_limit: expected a positive value'),
    ({'mutation_rate': 1.5}, r'mutation_rate: expected a probability in \[0, 1\]'),
    ({'bit_widths': (1, 7)}, 'bit_widths: expected 2..53 bits'),
])
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        minimize_elga(_sphere(TARGET), **kwargs)
