# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Figures as PNG files: matplotlib's object API, no pyplot, so no display or backend state."""

from pathlib import Path

from matplotlib.figure import Figure
import numpy as np

#: The Adjoint paper's figure number of each regression's histogram.
HISTOGRAM_FIGURES = {'ridge': 2, 'lasso': 3, 'elasticnet': 4}
TITLES = {'ridge': 'Ridge', 'lasso': 'LASSO', 'elasticnet': 'Elastic Net'}


def distance_histograms(distances: dict, out_dir) -> list:
    """
    Write Fig. 2-4: histograms of the distance error (mm), measured vs each regression.

    ``distances`` maps 'measured' and regression names to arrays of test distances in mm.
    Returns the written paths.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    measured = np.asarray(distances['measured'])
    written = []
    for name, figure_number in HISTOGRAM_FIGURES.items():
        if name not in distances:
            continue
        modelled = np.asarray(distances[name])
        bins = np.linspace(0.0, max(measured.max(), modelled.max()), 40)
        figure = Figure(figsize=(6.4, 4.0), dpi=100)
        axes = figure.subplots()
        axes.hist(measured, bins, alpha=0.6, label=f'nominal (mean {measured.mean():.3f} mm)')
        axes.hist(modelled, bins, alpha=0.6,
                  label=f'{TITLES[name]} (mean {modelled.mean():.3f} mm)')
        axes.set_xlabel('distance error (mm)')
        axes.set_ylabel('test poses')
        axes.set_title(f'Fig. {figure_number}: distance error, {TITLES[name]} regression')
        axes.legend()
        figure.tight_layout()
        path = out_dir / f'fig{figure_number}_{name}.png'
        figure.savefig(path)
        written.append(path)
    return written
