# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The HTML report: every section and figure, for the methods that have them."""

from html.parser import HTMLParser

from calib_ros.cli import main
import pytest


class _Page(HTMLParser):
    """Collects the images, the h2 headings and the text of a page."""

    def __init__(self):
        super().__init__()
        self.images, self.headings, self.text, self._tag = [], [], [], None

    def handle_starttag(self, tag, attrs):
        self._tag = tag
        if tag == 'img':
            self.images.append(dict(attrs)['src'])

    def handle_endtag(self, tag):
        self._tag = None

    def handle_data(self, data):
        if self._tag == 'h2':
            self.headings.append(data.strip())
        self.text.append(data)


@pytest.fixture(scope='module')
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    assert main(['simulate', '--out', str(out), '--split', 'pose']) == 0
    return out


@pytest.mark.parametrize('method, figures', [
    ('elga-relm', {'axis_errors.png', 'distance_histograms.png', 'residual_vectors.png',
                   'convergence.png'}),
    # Its residual stage here is a joint-space correction, which has a figure of its own.
    ('lm-relm', {'axis_errors.png', 'distance_histograms.png', 'residual_vectors.png',
                 'joint_correction.png'}),
])
def test_report_page_has_its_sections_and_figures(simulated, tmp_path, method, figures, capsys):
    model = tmp_path / 'model.json'
    assert main(['calibrate', '--data', str(simulated / 'train.csv'), '--out', str(model),
                 '--method', method, '--seed', '0']) == 0
    out = tmp_path / 'report'
    assert main(['report', '--model', str(model), '--data', str(simulated / 'test.csv'),
                 '--out', str(out)]) == 0
    page = _Page()
    page.feed((out / 'index.html').read_text(encoding='utf-8'))
    assert page.headings == ['Errors (Table 4)', 'Figures', 'Parameters', 'Identifiability',
                             'Outliers']
    assert set(page.images) == figures
    for name in figures:
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = ' '.join(page.text)
    if method == 'lm-relm':
        assert 'cannot be told apart' in text and 'held' in text
        assert 'residual stage: ' in text and 'mrad' in text
        assert 'No training sample was flagged as an outlier.' in text
    else:
        # A GA identifies a..h without standard deviations, and analyses nothing else.
        assert 'not estimated' in text and 'ELGA training RMSE' in text
        assert 'Not analysed by elga-relm' in text and 'Not checked by elga-relm' in text
