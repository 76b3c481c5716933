# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Command-line interface: ``python -m calib_ros <command>`` (docs/cli.md).

The parser (:mod:`.parser`) names every command; the commands on files are in
:mod:`.files`, the papers' experiments in :mod:`.experiment`, the commands that run the ROS
graph or its bags in :mod:`.graph`. Interfaces are SI; printed reports are in millimetres.
Errors of the user's making (bad files, bad settings) print one line naming the problem and
exit with status 2.
"""

import sys

from calib_ros.cli.parser import build_parser
from calib_ros.errors import CalibRosError
from threadpoolctl import threadpool_limits


def main(argv=None) -> int:
    """Run the CLI; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        # The matrices here are small (a RELM's is one hidden layer square): on a few cores
        # BLAS threads cost more than they give (bench/bench_relm.py measures both).
        with threadpool_limits(limits=1, user_api='blas'):
            return args.run(args)
    except CalibRosError as err:
        print(f'calib_ros {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130   # Ctrl-C: the command stopped, as the user asked
