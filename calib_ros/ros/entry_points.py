# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The executables' entry points: each honours SIGINT from its first instant, then runs.

A process started as a background job of a non-interactive shell inherits SIGINT ignored
(POSIX), and Python then installs no handler for it. ``rclpy.init`` installs its own anyway,
so a node stops on SIGINT once it is up; but one sent during the second or two of imports
before that was lost, and the node ran on. This module imports only the standard library, so
the handler is in place before anything slow is imported; the node's own module comes after.
"""

import importlib
import signal


def _run(module: str) -> None:
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        main = importlib.import_module(module).main
    except KeyboardInterrupt:
        raise SystemExit(130) from None   # stopped while starting: nothing to clean up yet
    main()


def bag_replay() -> None:
    """Run ``bag_replay``."""
    _run('calib_ros.ros.nodes.bag_replay')


def calibrator() -> None:
    """Run ``calibrator``."""
    _run('calib_ros.ros.nodes.calibrator')


def campaign_runner() -> None:
    """Run ``campaign_runner``."""
    _run('calib_ros.ros.nodes.campaign_runner')


def joint_state_node() -> None:
    """Run ``joint_state_node``."""
    _run('calib_ros.ros.nodes.joint_state_node')


def tracker_bridge() -> None:
    """Run ``tracker_bridge``."""
    _run('calib_ros.ros.nodes.tracker_bridge')
