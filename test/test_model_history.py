# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Which recalibrated model may become active, and the history of the accepted ones."""

import json
import os

from calib_ros.workflow.model_history import activation_refusal, ModelHistory


def _report(after, rigid, incumbent=None):
    report = {'model_id': 'lm-new', 'after': {'rmse_total': after}, 'warnings': ['few poses'],
              'rigid_after': {'rmse_total': rigid}, 'better_than_rigid': after <= rigid}
    if incumbent is not None:
        report.update(incumbent_after={'rmse_total': incumbent},
                      better_than_incumbent=after <= incumbent)
    return report


def test_a_model_is_activated_only_where_it_beats_the_rigid_fit_and_the_active_model():
    assert activation_refusal(_report(2.0, 5.0), '') == ''
    assert activation_refusal(_report(2.0, 5.0, incumbent=2.5), 'lm-old') == ''
    worse_than_rigid = activation_refusal(_report(6.0, 5.0), '')
    assert worse_than_rigid == ('not activated: the new model lm-new validates worse than the '
                                'rigid fit on the held-out poses (RMSE 6.00 mm > 5.00 mm); no '
                                'model active; warning: few poses')
    assert 'kept model lm-old' in activation_refusal(_report(6.0, 5.0, incumbent=1.0), 'lm-old')
    assert activation_refusal(_report(2.0, 5.0, incumbent=1.5), 'lm-old').startswith(
        'kept model lm-old: the new model lm-new validates worse on the same held-out poses '
        '(RMSE 2.00 mm > 1.50 mm)')


def test_the_history_keeps_every_accepted_model_and_offers_the_active_one_first(tmp_path):
    history = ModelHistory(tmp_path / 'model.json')
    assert history.candidates() == []
    for age, model_id in enumerate(('first', 'second')):
        history.keep({'method': 'lm', 'id': model_id}, model_id)
        # Seconds apart, as recalibrations are: the order is the files' times.
        stamp = 1_800_000_000 + 10 * age
        os.utime(history.directory / f'{model_id}.json', (stamp, stamp))
    assert json.loads((tmp_path / 'model.json').read_text(encoding='utf-8'))['id'] == 'second'
    assert history.candidates() == [tmp_path / 'model.json', history.directory / 'second.json',
                                    history.directory / 'first.json']
