# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

import subprocess
import sys

import pytest

#: ament_flake8 as `ament_flake8` runs it, over the working directory.
LINT = 'import sys; from ament_flake8.main import main; sys.exit(main([]))'


@pytest.mark.flake8
@pytest.mark.linter
@pytest.mark.process
def test_flake8():
    # In a process of its own: flake8 forks its checkers, and a fork of a pytest worker that
    # ran a live test before (the middleware's threads still in it) can crash or hang.
    result = subprocess.run([sys.executable, '-c', LINT], capture_output=True, text=True,
                            timeout=600, check=False)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-3000:]
