# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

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


def marker_picture(layers: dict, path, title='calibrator/markers') -> Path:
    """
    Write a 3-D view of the calibrator's RViz markers, as RViz draws them, to ``path`` (PNG).

    ``layers``: {namespace: (points (n, 3) m, colours (n, 4) RGBA)}, as
    :func:`calib_ros.ros.wire.markers.marker_layers` reads a received marker array.
    """
    figure = Figure(figsize=(7.0, 6.0), dpi=110)
    axes = figure.add_subplot(projection='3d')
    styles = {'measured': ('o', 14, 'stored samples, measured'),
              'predicted': ('.', 10, "the model's predictions"),
              'checks': ('D', 30, 'check dwells (colour: verdict)')}
    for name, (marker, size, label) in styles.items():
        if name in layers:
            points, colours = layers[name]
            axes.scatter(*points.T, c=colours, marker=marker, s=size, label=label,
                         depthshade=False)
    if 'residuals' in layers:
        points, colours = layers['residuals']
        for start, end, colour in zip(points[0::2], points[1::2], colours[0::2]):
            axes.plot(*np.stack([start, end]).T, color=colour, linewidth=1.0)
        axes.plot([], [], color='tab:red', label='residuals, scaled (green 0 .. red 3x RMS)')
    axes.set_xlabel('x (m)')
    axes.set_ylabel('y (m)')
    axes.set_zlabel('z (m)')
    axes.set_title(title)
    axes.legend(loc='upper left', fontsize='small')
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    return path
