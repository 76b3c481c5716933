# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""``python -m calib_ros``: the command-line interface."""

import sys

from calib_ros.cli import main

sys.exit(main())
