# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The localhost discovery profile that the demo, the tests and the launch file load.

Fast DDS reads its profile when a participant is created, from the file that
``FASTRTPS_DEFAULT_PROFILES_FILE`` names, so it has to be in the environment before
``rclpy.init`` and in every process started after: :func:`localhost_environment`. Importing
this module imports no ROS.
"""

import os
from pathlib import Path

#: calib_ros's Fast DDS 2.14 profile for a graph on one host (see the file's comments).
PROFILE = Path(__file__).resolve().parents[2] / 'data' / 'fastdds_localhost.xml'
PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def localhost_environment(environment=None) -> dict:
    """
    Return ``environment`` (default: this process's, changed in place) with the profile.

    A profile the user already chose is kept; so is a discovery range already set.
    """
    environment = os.environ if environment is None else environment
    environment.setdefault(PROFILE_VARIABLE, str(PROFILE))
    environment.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return environment
