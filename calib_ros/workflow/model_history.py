# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Which model may become active, and where the accepted ones are kept.

A recalibration's model becomes active only where it validates at least as well as the rigid
fit, and as the active model, on the same held-out poses (:func:`activation_refusal`): never
a model worse than placing the nominal arm, not even the first one. Every accepted model,
recalibrated or healed, is kept in the history, ``models/<model id>.json`` beside the active
one's ``model_path`` (:class:`ModelHistory`); at start the active file is read, or where it
is unreadable the newest readable one of the history. The calibrator node and its heal share
these rules.
"""

from pathlib import Path

from calib_ros.workflow.model_io import save_model


def activation_refusal(report: dict, active_id: str) -> str:
    """
    Return why the model of a recalibration's ``report`` must not be activated ('' if it may).

    ``active_id`` is the active model's id ('' for none); the report is
    :func:`calib_ros.workflow.recalibration.recalibrate`'s.
    """
    new, after = report['model_id'], report['after']['rmse_total']
    warnings = ''.join(f'; warning: {text}' for text in report['warnings'])
    if not report['better_than_rigid']:
        kept = f'kept model {active_id}' if active_id else 'no model active'
        return (f'not activated: the new model {new} validates worse than the rigid fit on '
                f'the held-out poses (RMSE {after:.2f} mm > '
                f'{report["rigid_after"]["rmse_total"]:.2f} mm); {kept}{warnings}')
    if not report.get('better_than_incumbent', True):
        return (f'kept model {active_id}: the new model {new} validates worse on the same '
                f'held-out poses (RMSE {after:.2f} mm > '
                f'{report["incumbent_after"]["rmse_total"]:.2f} mm){warnings}')
    return ''


class ModelHistory:
    """The active model's file and the history of every accepted model beside it."""

    def __init__(self, model_path):
        self.model_path = Path(model_path)
        self.directory = self.model_path.parent / 'models'

    def keep(self, document: dict, model_id: str) -> None:
        """
        Keep ``document`` in the history, then make it the active file.

        Each write is atomic: a full disk leaves the active file as it was, and raises the
        StorageError that says so before the model is activated.
        """
        save_model(document, self.directory / f'{model_id}.json')
        save_model(document, self.model_path)

    def candidates(self) -> list:
        """Return the files to load the active model from, in order: the active, then newest."""
        history = sorted(self.directory.glob('*.json'), key=lambda path: path.stat().st_mtime,
                         reverse=True)
        return [path for path in [self.model_path, *history] if path.exists()]
