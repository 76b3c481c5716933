# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""A bag from an untrusted source cannot crash, hang or exhaust the replay (bounded fuzz)."""

import json
from pathlib import Path
import resource
import subprocess
import sys

from calib_ros.ros.tools.recording import record_twin

HERE = Path(__file__).resolve().parent
CASES = 150
MEMORY_LIMIT = 2 * 1024 ** 3


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def test_mutated_mcap_files_read_or_fail_with_a_bag_error(tmp_path):
    record_twin(tmp_path / 'bag', n_poses=3, repeats=1)
    source = next((tmp_path / 'bag').glob('*.mcap'))
    work = tmp_path / 'work'
    work.mkdir()
    result = subprocess.run(
        [sys.executable, str(HERE / 'fuzz_bag_reader.py'), str(source), str(work), str(CASES),
         '7'], capture_output=True, text=True, timeout=300, preexec_fn=_limit_memory)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.splitlines()[-1])
    outcomes = report['outcomes']
    assert outcomes['read'] + outcomes['bag_error'] == CASES
    # Both outcomes occur: the mutations reach past the header, and many are caught.
    assert outcomes['bag_error'] > 0 and outcomes['read'] > 0
    # Every mutated message is fed or counted rejected by reason, none lost silently.
    assert outcomes['messages_fed'] + outcomes['messages_rejected'] == CASES
    assert report['rejected'].get('/joint_states:undecodable', 0) > 0
    # The calibrator's own CDR readers: a view or a CdrError, never another exception.
    assert outcomes['cdr_read'] + outcomes['cdr_error'] == CASES
    assert outcomes['cdr_error'] > 0 and outcomes['cdr_read'] > 0
    assert report['slowest_s'] < 10.0, report
