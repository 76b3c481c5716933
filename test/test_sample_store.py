# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0


"""The sample store: durable samples, one robot's joints, the CSV export."""

from calib_ros.errors import DatasetError
from calib_ros.workflow.dataset import read_csv
from calib_ros.workflow.pairing import Sample
from calib_ros.workflow.sample_store import SampleStore
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest


def _sample(i, joints=None, source='auto'):
    joints = np.full(6, 0.01 * i) if joints is None else joints
    return Sample(i * 10**9, i * 10**9 + 10**9, joints, np.array([3.0 + i, 0.1, 1.5]), 11, 10,
                  source, 1e-4)


def test_store_persists_across_reopen_and_exports_csv(tmp_path):
    path = tmp_path / 'samples.sqlite3'
    store = SampleStore(path)
    ids = [store.append(_sample(i)) for i in range(5)]
    assert ids == [1, 2, 3, 4, 5] and len(store) == 5
    store.close()
    again = SampleStore(path)
    assert len(again) == 5
    dataset = again.dataset()
    assert_allclose(dataset.joints[3], np.full(6, 0.03))
    assert_allclose(dataset.stamps, np.arange(5) + 0.5)
    assert again.export_csv(tmp_path / 'out.csv') == 5
    assert_array_equal(read_csv(tmp_path / 'out.csv').positions, dataset.positions)


def test_store_of_another_robot_is_refused(tmp_path):
    SampleStore(tmp_path / 's.sqlite3').close()
    with pytest.raises(DatasetError, match='joint_names'):
        SampleStore(tmp_path / 's.sqlite3', ('j1', 'j2'), ('revolute',) * 2)


def test_what_is_read_while_samples_and_checks_come_in_is_what_a_fresh_read_gives(tmp_path):
    """The reads are incremental (only the rows stored since); they must miss and repeat none."""
    path = tmp_path / 'samples.sqlite3'
    store = SampleStore(path)
    rng = np.random.default_rng(3)
    store.activate('m1')   # every sample from here on is a check of it, once checked
    for _ in range(6):
        for i in range(int(rng.integers(0, 4))):
            store.append(_sample(len(store) + 1))
        if rng.random() < 0.7:
            ids, _, positions = store.unchecked('m1')
            store.add_checks('m1', ids, positions * 0.0 + 1e-3, ['holds'] * len(ids))
        # Read between the writes, as the calibrator does after every sample.
        read = store.dataset()
        assert len(read) == len(store)
        fresh = SampleStore(path)
        try:
            assert_array_equal(read.joints, fresh.dataset().joints)
            assert_array_equal(read.stamps, fresh.dataset().stamps)
            for ours, theirs in zip(store.checks('m1'), fresh.checks('m1')):
                assert_array_equal(np.asarray(ours), np.asarray(theirs))
        finally:
            fresh.close()
    assert not read.joints.flags.writeable, 'shared with later reads: read-only'
    store.close()
