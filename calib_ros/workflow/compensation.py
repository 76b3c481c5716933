# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Target pre-compensation: the joint command whose calibrated position reaches a target.

The roof bolter has six joints for a three-coordinate target, so the solution is a damped
least-squares (Levenberg-Marquardt) walk from a start command: each step is the smallest
joint change that closes the error, which keeps the arm near where it starts. The model is
any fitted method's ``predict`` (residual stage included); its Jacobian is taken by central
differences, so every method is compensated alike. Joints stay within their limits.
"""

from calib_ros.errors import CalibrationError
import numpy as np

#: Joint step of the central differences (rad or m).
JACOBIAN_STEP = 1e-5


def solve_command(predict, target, start, limits, tolerance=1e-5, max_iter=100,
                  damping=1e-3) -> tuple:
    """
    Return (command (n,), reached (3,), error m) for one ``target`` (3,) m.

    ``predict`` maps joints (N, n) to positions (N, 3); ``limits`` (n, 2). Raises
    CalibrationError when the target cannot be reached within the limits.
    """
    q = np.clip(np.asarray(start, dtype=float), limits[:, 0], limits[:, 1])
    target = np.asarray(target, dtype=float)
    n = q.size
    for _ in range(max_iter):
        probes = np.vstack([q, q + JACOBIAN_STEP * np.eye(n), q - JACOBIAN_STEP * np.eye(n)])
        positions = predict(probes)
        error = target - positions[0]
        if np.linalg.norm(error) < tolerance:
            return q, positions[0], float(np.linalg.norm(error))
        jacobian = ((positions[1:n + 1] - positions[n + 1:]) / (2 * JACOBIAN_STEP)).T
        step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping ** 2 * np.eye(3),
                                            error)
        q = np.clip(q + step, limits[:, 0], limits[:, 1])
    reached = predict(q[None])[0]
    residual = float(np.linalg.norm(target - reached))
    if residual > 100 * tolerance:
        raise CalibrationError(f'target {np.round(target, 4).tolist()} m not reached within the '
                               f'joint limits: {residual * 1e3:.1f} mm short')
    return q, reached, residual


def solve_trajectory(predict, targets, start, limits, **kwargs) -> np.ndarray:
    """Return commands (N, n) for targets (N, 3), each solved from the one before."""
    commands = []
    q = np.asarray(start, dtype=float)
    for target in np.asarray(targets, dtype=float):
        q, _, _ = solve_command(predict, target, q, limits, **kwargs)
        commands.append(q)
    return np.array(commands)


def iii_trajectory(centre, stroke=0.6, spacing=0.5, n_points=100) -> np.ndarray:
    """
    Return the "III" trajectory of the paper's validation (Fig. 10): three vertical strokes.

    Three bolting columns ``spacing`` m apart in y around ``centre`` (3,) m, each a stroke of
    ``stroke`` m upwards in z, visited in turn: ``n_points`` targets (N, 3) m in all.
    """
    centre = np.asarray(centre, dtype=float)
    per_stroke = np.array_split(np.arange(n_points), 3)
    points = []
    for column, indices in zip((-1, 0, 1), per_stroke):
        heights = np.linspace(-stroke / 2, stroke / 2, len(indices))
        for height in heights:
            points.append(centre + [0.0, column * spacing, height])
    return np.array(points)
