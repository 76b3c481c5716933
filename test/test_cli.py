# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The command-line interface, run in-process and as ``python -m calib_ros``."""

import json
from pathlib import Path
import subprocess
import sys

from calib_ros.cli import main
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    assert main(['simulate', '--out', str(out), '--seed', '2', '--split', 'pose']) == 0
    return out


def test_simulate_writes_the_split_and_its_floor(simulated):
    train = (simulated / 'train.csv').read_text(encoding='utf-8').splitlines()
    test = (simulated / 'test.csv').read_text(encoding='utf-8').splitlines()
    assert len(train) == 301 and len(test) == 61
    summary = json.loads((simulated / 'simulation.json').read_text(encoding='utf-8'))
    assert summary['split'] == 'pose' and summary['seed'] == 2
    assert summary['test']['floor']['rmse_total'] < summary['test']['before']['rmse_total']


def test_calibrate_then_evaluate_json(simulated, capsys):
    model = simulated / 'model.json'
    assert main(['calibrate', '--data', str(simulated / 'train.csv'), '--out', str(model),
                 '--seed', '1']) == 0
    capsys.readouterr()
    assert main(['evaluate', '--model', str(model), '--data', str(simulated / 'test.csv'),
                 '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {'n', 'units', 'before', 'after', 'reduction_pct'}
    assert report['n'] == 60 and report['units'] == 'mm'
    for part in ('before', 'after'):
        assert set(report[part]) == {'rmse', 'mae', 'maxe', 'rmse_total'}
        assert all(len(report[part][k]) == 3 for k in ('rmse', 'mae', 'maxe'))
    assert min(report['reduction_pct']['rmse']) >= 78.0
    assert max(report['after']['maxe']) < 30.0


def test_evaluate_prints_a_table(simulated, capsys):
    model = simulated / 'elga.json'
    assert main(['calibrate', '--data', str(simulated / 'train.csv'), '--out', str(model),
                 '--method', 'elga', '--seed', '1']) == 0
    assert main(['evaluate', '--model', str(model), '--data', str(simulated / 'test.csv')]) == 0
    out = capsys.readouterr().out
    assert 'elga model' in out and 'reduction (%)' in out


def test_experiment_prints_table4_with_the_floor(capsys):
    assert main(['experiment']) == 0
    out = capsys.readouterr().out
    for label in ('Before calibration (mm)', 'After ELGA (mm)', 'After ELGA-RELM (mm)',
                  'After ELGA-RELM (%)', 'Twin floor (mm)', 'split by sample'):
        assert label in out


def test_user_errors_exit_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / 'bad.csv'
    bad.write_text('stamp,x\n1,2\n', encoding='utf-8')
    assert main(['calibrate', '--data', str(bad), '--out', str(tmp_path / 'm.json')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('calib_ros calibrate: error: ') and 'bad header' in err
    assert not (tmp_path / 'm.json').exists()
    assert main(['experiment', '--tables', '9']) == 2
    assert "--tables: unknown ['9']" in capsys.readouterr().err


def test_module_entry_point():
    result = subprocess.run([sys.executable, '-m', 'calib_ros', '--help'], cwd=ROOT,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0
    for command in ('simulate', 'calibrate', 'evaluate', 'experiment'):
        assert command in result.stdout
