# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Where a recalibration's HTML report goes, and writing it from a model document."""

from pathlib import Path

from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import model_from_document
from calib_ros.workflow.recalibration import model_id_of
from threadpoolctl import threadpool_limits


def report_page(report_dir, model_id) -> Path:
    """Return where :func:`write_report_of` puts the HTML report of ``model_id``."""
    return Path(report_dir) / model_id / 'index.html'


def write_report_of(document, test: Dataset, report_dir, robot=None) -> Path:
    """Write the HTML report of a model document on its held-out samples; return the page."""
    # matplotlib only where a page is drawn (the calibrator's worker), not where it is asked for.
    from calib_ros.reporting.report import write_report
    model = model_from_document(document, robot)
    model_id = model_id_of(document)
    with threadpool_limits(limits=1, user_api='blas'):
        return write_report(model, test, report_page(report_dir, model_id).parent,
                            title=f'Recalibration {model_id}: held-out poses')
