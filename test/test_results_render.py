# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The benchmarks' results files and the Markdown rendered from them (bench/render_results.py)."""

import importlib
import json
from pathlib import Path
import shutil
import sys

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'bench'
sys.path.insert(0, str(BENCH))
render_results = importlib.import_module('render_results')


def test_the_rendered_results_are_those_of_the_results_files():
    assert render_results.main(['--check']) == 0


@pytest.mark.parametrize('path', sorted((BENCH / 'results').glob('*.json')),
                         ids=lambda path: path.name)
def test_every_results_file_names_its_run_and_its_bench_renders_it(path):
    results = json.loads(path.read_text(encoding='utf-8'))
    assert {'commit', 'date', 'machine'} <= set(results)
    assert len(results['commit']) == 40
    bench = importlib.import_module(f'bench_{path.stem}')
    assert '--json' in (BENCH / f'bench_{path.stem}.py').read_text(encoding='utf-8')
    assert '| ' in bench.render(results)


def test_a_changed_figure_makes_the_docs_stale_until_rendered(tmp_path, monkeypatch):
    results = tmp_path / 'results'
    shutil.copytree(BENCH / 'results', results)
    docs = tmp_path / 'results.md'
    docs.write_text((BENCH.parent / 'docs' / 'results.md').read_text(encoding='utf-8'))
    monkeypatch.setattr(render_results, 'RESULTS', results)
    monkeypatch.setattr(render_results, 'INDEX', results / 'README.md')
    monkeypatch.setattr(render_results, 'DOCS', docs)
    monkeypatch.setattr(render_results, 'HERE', tmp_path)
    assert render_results.main(['--check']) == 0
    campaign = json.loads((results / 'campaign.json').read_text())
    campaign['roof_bolter/elga-relm']['runs'][0]['enough_at']['calibrator'] = 999
    (results / 'campaign.json').write_text(json.dumps(campaign))
    assert render_results.main(['--check']) == 1
    assert render_results.main([]) == 0
    assert render_results.main(['--check']) == 0
    for path in (results / 'README.md', docs):
        assert ' 999, 32, 34, 33, 30 |' in path.read_text()


def test_table4_over_seeds_gives_each_rows_mean_range_and_seeds():
    experiments = importlib.import_module('bench_experiments')
    tables = [{'rows': {'lm': {'rmse_total': value}, 'floor': {'rmse_total': 4.0}}}
              for value in (3.0, 4.5, 3.6)]
    rows = experiments.over_seeds(tables)
    assert rows['lm'] == {'mean': pytest.approx(3.7), 'min': 3.0, 'max': 4.5,
                          'per_seed': [3.0, 4.5, 3.6]}
    assert rows['floor']['min'] == rows['floor']['max'] == 4.0
