# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

import configparser
from pathlib import Path

import ament_flake8
from ament_flake8.main import main_with_errors
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(tmp_path):
    # ament's configuration, with one job: flake8's checker processes are forks of this one,
    # and a fork of a pytest worker that ran a live test before (./scripts/test mixes the
    # tiers; the middleware's threads are still in it) can crash or hang.
    config = configparser.ConfigParser()
    config.read(Path(ament_flake8.__file__).parent / 'configuration' / 'ament_flake8.ini')
    config['flake8']['jobs'] = '1'
    path = tmp_path / 'ament_flake8.ini'
    with open(path, 'w', encoding='utf-8') as file:
        config.write(file)
    rc, errors = main_with_errors(argv=['--config', str(path)])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
