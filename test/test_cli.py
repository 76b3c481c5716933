# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The command-line interface, run in-process and as ``python -m calib_ros``."""

import json
from pathlib import Path
import re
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
        assert set(report[part]) == {'rmse', 'mae', 'maxe', 'rmse_total', 'distance'}
        assert all(len(report[part][k]) == 3 for k in ('rmse', 'mae', 'maxe'))
    assert min(report['reduction_pct']['rmse']) >= 78.0
    assert max(report['after']['maxe']) < 30.0


@pytest.mark.parametrize('method', ['elga', 'elga-relm'])
def test_evaluate_prints_a_table(simulated, capsys, method):
    model = simulated / f'{method}.json'
    assert main(['calibrate', '--data', str(simulated / 'train.csv'), '--out', str(model),
                 '--method', method, '--seed', '1']) == 0
    assert main(['evaluate', '--model', str(model), '--data', str(simulated / 'test.csv')]) == 0
    out = capsys.readouterr().out
    assert f'{method} model' in out and 'reduction (%)' in out


def test_lm_with_estimate_base_calibrates_points_in_the_tracker_frame(simulated, tmp_path,
                                                                      capsys):
    from calib_ros.workflow.dataset import read_csv
    from calib_ros.kinematics.registration import RigidTransform
    import numpy as np
    from scipy.spatial.transform import Rotation
    tracker = RigidTransform(Rotation.from_rotvec([0.0, 0.01, -1.2]).as_matrix(),
                             np.array([-2.0, 6.0, 0.4]))
    for name in ('train', 'test'):
        part = read_csv(simulated / f'{name}.csv')
        part.positions = tracker.apply(part.positions)
        part.to_csv(tmp_path / f'{name}.csv')
    model = tmp_path / 'model.json'
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model),
                 '--method', 'lm', '--estimate-base', '--estimate-tool']) == 0
    assert 'base_x ±' in capsys.readouterr().out
    assert main(['evaluate', '--model', str(model), '--data', str(tmp_path / 'test.csv'),
                 '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['before']['rmse_total'] < 100.0 and report['after']['rmse_total'] < 6.0


def test_calibrate_warns_of_a_joint_the_poses_do_not_move(tmp_path, capsys):
    from calib_ros.sim.twin import RoofBolterTwin
    import numpy as np
    twin = RoofBolterTwin()
    poses = twin.plan_poses(rng=np.random.default_rng(0))
    poses[:, 4] = 0.1   # mast swing held
    twin.acquire(poses, rng=np.random.default_rng(1)).to_dataset().to_csv(tmp_path / 'd.csv')
    assert main(['calibrate', '--data', str(tmp_path / 'd.csv'), '--out',
                 str(tmp_path / 'm.json'), '--method', 'elga', '--seed', '0']) == 0
    warnings = [line for line in capsys.readouterr().out.splitlines()
                if line.startswith('warning: ')]
    assert len(warnings) == 2 and 'the poses hold mast_swing within' in warnings[0]
    # ... and the campaign leaves out most of its range, with the error predicted there.
    assert 'mast_swing [94, 112] mrad of [-800, 800] (1 %)' in warnings[1]
    assert 'mm RMS (range-disjoint CV)' in warnings[1]


def test_experiment_prints_table4_with_the_floor(capsys):
    # The auto row is left out here: test_lm checks auto, and its CV costs a minute.
    assert main(['experiment', '--no-auto', '--split', 'pose']) == 0
    out = capsys.readouterr().out
    for label in ('Before calibration (mm)', 'After ELGA (mm)', 'After ELGA-RELM (mm)',
                  'After ELGA-RELM (%)', 'Twin floor (mm)', 'split by pose'):
        assert label in out
    assert 'auto' not in out


def test_user_errors_exit_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / 'bad.csv'
    bad.write_text('stamp,x\n1,2\n', encoding='utf-8')
    assert main(['calibrate', '--data', str(bad), '--out', str(tmp_path / 'm.json')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('calib_ros calibrate: error: ') and 'bad header' in err
    assert not (tmp_path / 'm.json').exists()
    assert main(['experiment', '--tables', '9']) == 2
    assert "--tables: unknown ['9']" in capsys.readouterr().err


@pytest.mark.process
def test_module_entry_point():
    result = subprocess.run([sys.executable, '-m', 'calib_ros', '--help'], cwd=ROOT,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0
    for command in ('simulate', 'calibrate', 'evaluate', 'experiment'):
        assert command in result.stdout


def test_register_writes_tracker_bridge_parameters(tmp_path, capsys):
    import numpy as np
    from scipy.spatial.transform import Rotation
    import yaml
    rng = np.random.default_rng(3)
    rotation = Rotation.from_euler('xyz', [0.02, -0.01, 1.2])
    tracker = rng.uniform(-2000, 2000, (4, 3))
    base = rotation.apply(tracker) + [8000.0, -1500.0, 300.0]
    for name, points in (('tracker', tracker), ('base', base)):
        rows = ['x,y,z'] + [','.join(repr(float(v)) for v in row) for row in points]
        (tmp_path / f'{name}.csv').write_text('\n'.join(rows) + '\n', encoding='utf-8')
    out = tmp_path / 'bridge.yaml'
    assert main(['register', '--tracker', str(tmp_path / 'tracker.csv'), '--base',
                 str(tmp_path / 'base.csv'), '--units', 'mm', '--out', str(out)]) == 0
    assert 'RMS residual 0.000 mm' in capsys.readouterr().out
    parameters = yaml.safe_load(out.read_text(encoding='utf-8'))['tracker_bridge'][
        'ros__parameters']
    np.testing.assert_allclose(parameters['tracker_to_base_translation'], [8.0, -1.5, 0.3],
                               atol=1e-9)
    quaternion = parameters['tracker_to_base_rotation']
    assert Rotation.from_quat(quaternion).approx_equal(rotation, atol=1e-9)


@pytest.mark.process
def test_demo_runs_the_live_graph(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'calib_ros', 'demo', '--poses', '20', '--repeats', '3',
         '--fresh', '2', '--out', str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
        timeout=180, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    # What was sent and what was stored: at least 95 % of the plan's dwells.
    stored, planned = (int(v) for v in re.search(r'campaign over in \d+ s: (\d+) of (\d+) '
                                                 r'dwells stored', out).groups())
    assert planned == 60 and stored >= 0.95 * planned, out
    assert 'recalibrated: model elga-relm-' in out
    # The live table has its rows: one per fresh pose asked for.
    assert len(re.findall(r'^  pose \d: nominal \|e\| ', out, re.MULTILINE)) == 2, out
    assert 'mean distance error: nominal' in out
    page = Path(out.split('report with figures: ')[1].splitlines()[0])
    assert page.parent.parent == tmp_path / 'data' / 'reports' and page.is_file()
    nominal, corrected = (float(v.split()[0]) for v in
                          out.split('mean distance error: nominal ')[1].split(' -> corrected '))
    assert corrected < 0.2 * nominal
    for name in ('calibrator', 'tracker_bridge', 'joint_state_node'):
        assert (tmp_path / f'{name}.log').exists()


def test_calibrate_adjoint_on_a_robot_description_in_the_tracker_frame(tmp_path, capsys):
    from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
    from calib_ros.workflow.dataset import Dataset
    from calib_ros.kinematics.robot import description_of
    import numpy as np
    import yaml
    twin = ArmTwin(ArmTwinConfig(n_poses=100, seed=3, tracker_translation=(1.5, 0.5, 0.2),
                                 tracker_rotation=(0.0, 0.0, 0.7), tool_offset=(0, 0, 0.03)))
    joints, measured = twin.experiment()
    robot = tmp_path / 'iiwa.yaml'
    robot.write_text(yaml.safe_dump(description_of(twin.nominal)), encoding='utf-8')
    arm = twin.nominal
    for name, rows in (('train', slice(0, 50)), ('test', slice(50, None))):
        Dataset(np.arange(100.0)[rows], joints[rows], measured[rows], arm.joint_names,
                arm.joint_types).to_csv(tmp_path / f'{name}.csv')
    model = tmp_path / 'model.json'
    common = ['--robot', str(robot)]
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model),
                 '--method', 'adjoint-ridge', '--estimate-base', '--estimate-tool',
                 *common]) == 0
    out = capsys.readouterr().out
    assert 'base+target fit RMS' in out and ', seed ' in out
    # The regressions' verdict compares two out-of-fold figures on the same folds.
    assert 'out-of-fold pose-disjoint CV' in out and 'on the same folds' in out
    # The rigid fit draws nothing at random: no seed is printed for it (it said 'seed None').
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out',
                 str(tmp_path / 'rigid.json'), '--method', 'rigid', '--seed', '0',
                 '--estimate-base', '--estimate-tool', *common]) == 0
    assert 'seed' not in capsys.readouterr().out.splitlines()[0]
    assert main(['evaluate', '--model', str(model), '--data', str(tmp_path / 'test.csv'),
                 *common]) == 0
    out = capsys.readouterr().out
    assert 'distance error (mm): mean' in out
    # Without the description the model is refused: it is for another robot.
    assert main(['evaluate', '--model', str(model), '--data', str(tmp_path / 'test.csv')]) == 2
    assert "the model is for robot 'kuka_lbr_iiwa_7_r800'" in capsys.readouterr().err
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model),
                 '--method', 'elga', *common]) == 2
    error = capsys.readouterr().err
    assert "method elga does not apply to robot 'kuka_lbr_iiwa_7_r800'" in error
    assert 'methods that do: adjoint-elasticnet, adjoint-lasso, adjoint-ridge, auto' in error
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model),
                 '--method', 'elga', '--estimate-base']) == 2
    assert 'estimate_base (--estimate-base) is for adjoint-*, lm*, rigid, auto; elga works ' \
        'in the base frame' in capsys.readouterr().err


def test_experiment_adjoint_prints_table2_and_writes_the_histograms(tmp_path, capsys):
    assert main(['experiment', '--paper', 'adjoint', '--plots', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert 'Table 2 (Adjoint paper)' in out and 'elasticnet, paper stages' in out
    written = sorted(path.name for path in tmp_path.glob('*.png'))
    assert written == ['fig2_ridge.png', 'fig3_lasso.png', 'fig4_elasticnet.png']
    assert all((tmp_path / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for name in written)
    assert main(['experiment', '--paper', 'adjoint', '--tables', '4']) == 2
    assert "unknown ['4'] for --paper adjoint" in capsys.readouterr().err
