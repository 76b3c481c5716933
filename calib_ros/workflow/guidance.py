# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A campaign that guides itself: the next pose that tells most, and when to stop.

The geometric parameters that a calibration identifies (the roof bolter's of Appendix A and
its sensor offsets, a serial arm's Adjoint errors; :func:`calib_ros.workflow.planning.
parameter_jacobians`) have a Gaussian prior of ``prior_std`` (m or rad) and are measured
through the position Jacobian at the nominal geometry with noise ``noise_std`` (m per axis:
what a model of them leaves, sensor noise, backlash and unmodelled errors). The stored poses'
information ``M = P^-1 + sum J_i^T J_i / noise^2`` gives the parameters' posterior covariance
``M^-1``. The predicted held-out error is the RMS distance error over the candidates (poses
within the joint limits less a margin, or where the machine works), a fresh pose drawn like
them: ``sqrt(3 noise^2 + mean tr(J M^-1 J^T))``. The next pose is the candidate, not a pose
already stored, that

* ``i-optimal`` (the default): most cuts that predicted error, the mean prediction variance
  over the candidates (I-optimality, conditioned on what is stored);
* ``d-optimal``: most increases ``log det M`` (D-optimality conditioned on what is stored, as
  ``plan-poses`` is offline).

D-optimality spends its poses on the extremes that pin the parameters down, while the held-out
error is that of the poses where the machine works; on the twins the I-optimal campaigns
reached the fixed plans' error with fewer poses (bench/README.md, Guided campaigns). A pose
already stored is never proposed again: a repeat re-measures the same errors, and a model of
the residual errors learns nothing new from it. The expected gain is the
increase of ``log det M`` that the next pose brings (nats), whichever the criterion.

The stopping rule says "enough" once at least ``min_samples`` samples are stored (the
recalibration's minimum) and both its halves agree:

* the geometric stage: one more pose would cut the predicted error by less than
  ``enough_fraction`` of it; its parameters are then known well below the noise they are
  measured with;
* the whole method: its learning curve (:mod:`calib_ros.workflow.learning_curve`, the
  pose-disjoint CV error against the poses stored) is flat within its noise over the last
  ``curve_window`` poses.

The geometric half alone says enough too early where a residual stage (RELM, regressions)
still learns from each pose, and the curve alone can be flat by chance on a few noisy poses;
where each said enough against where the campaigns reached their error is in bench/README.md
(Guided campaigns). Methods without a Jacobian (RELM, regressions) are planned for the
geometric stage they build on.
"""

from dataclasses import dataclass

from calib_ros.errors import ConfigError
from calib_ros.workflow.learning_curve import is_flat
from calib_ros.workflow.planning import identifiable_jacobians
import numpy as np
from scipy.spatial import cKDTree

#: The criteria of the next pose.
CRITERIA = ('i-optimal', 'd-optimal')
#: Stored poses whose Jacobians are summed at a time: a bounded working set, whatever the
#: campaign's size.
SUM_CHUNK = 1000


@dataclass(frozen=True)
class GuidanceConfig:
    """
    The guidance's settings.

    ``criterion``: ``i-optimal`` or ``d-optimal`` (above). ``prior_std``: what the
    parameters may be off by before any pose (m or rad; the same
    scale as the least-squares stage's widest prior). ``noise_std``: the error per axis that
    a model of them leaves (m). ``margin``: the share of each joint's range kept clear of its
    limits (a hydraulic arm is not driven into its end stops). ``n_candidates``: random
    candidate poses, drawn once. ``spacing``: a candidate within this share of every joint's
    range of a stored pose counts as that pose. ``enough_fraction``: the geometric half of
    "enough": the next pose's predicted cut of the held-out error is below this share of it.
    ``curve_window``: the learning curve's half: its CV error fell by less than its standard
    error over this many poses (over fewer, curves still falling steeply had flattened within
    their noise by chance on the twins). ``min_samples``: "enough" needs at least this many
    samples (the fewest a recalibration accepts).
    """

    criterion: str = 'i-optimal'
    prior_std: float = 1e-2
    noise_std: float = 1e-3
    margin: float = 0.05
    n_candidates: int = 2000
    spacing: float = 0.1
    enough_fraction: float = 0.01
    curve_window: int = 10
    min_samples: int = 30
    seed: int = 0

    def __post_init__(self):
        if self.criterion not in CRITERIA:
            raise ConfigError(f'guidance: criterion must be one of {list(CRITERIA)}, got '
                              f'{self.criterion!r}')
        if not (self.prior_std > 0 and self.noise_std > 0):
            raise ConfigError('guidance: prior_std and noise_std must be > 0')
        if not 0 <= self.spacing < 1:
            raise ConfigError(f'guidance: spacing must be in [0, 1), got {self.spacing}')
        if not 0 <= self.margin < 0.5:
            raise ConfigError(f'guidance: margin must be in [0, 0.5), got {self.margin}')
        if self.n_candidates < 1 or self.min_samples < 0 or self.curve_window < 1 or \
                not 0 < self.enough_fraction < 1:
            raise ConfigError('guidance: n_candidates >= 1, min_samples >= 0, '
                              'curve_window >= 1 and 0 < enough_fraction < 1 needed')


@dataclass
class Guidance:
    """The next pose, what it is expected to tell, and whether the campaign has enough."""

    joints: np.ndarray
    gain: float
    predicted_error_m: float
    predicted_error_after_m: float
    parameter_stds: dict
    parameter_stds_after: dict
    n_poses: int
    geometric_enough: bool
    curve_flat: bool
    enough: bool

    def to_dict(self, joint_names) -> dict:
        """Return the guidance as plain data (mm for the errors, SI for the joints)."""
        return {'next_pose': dict(zip(joint_names, (float(v) for v in self.joints))),
                'expected_gain_nats': float(self.gain),
                'predicted_rmse_mm': float(self.predicted_error_m * 1e3),
                'predicted_rmse_after_mm': float(self.predicted_error_after_m * 1e3),
                'poses': self.n_poses, 'geometric_enough': self.geometric_enough,
                'curve_flat': self.curve_flat, 'enough': self.enough,
                'parameter_stds': self.parameter_stds,
                'parameter_stds_after': self.parameter_stds_after}


class CampaignGuide:
    """
    Plans the next pose of ``robot`` from the poses stored so far (arrays in, arrays out).

    The candidates are ``n_candidates`` random poses within the joint limits less the margin,
    or ``candidates`` (N, n) where the machine works (a box, a region of interest).
    """

    def __init__(self, robot, config: GuidanceConfig = GuidanceConfig(), candidates=None):
        self.robot, self.config = robot, config
        limits = np.asarray(robot.joint_limits, dtype=float)
        span = limits[:, 1] - limits[:, 0]
        if candidates is None:
            low, high = limits[:, 0] + config.margin * span, limits[:, 1] - config.margin * span
            rng = np.random.default_rng(config.seed)
            candidates = rng.uniform(low, high, (config.n_candidates, len(span)))
        self.candidates = np.asarray(candidates, dtype=float).reshape(-1, len(span))
        self.low, self.high = self.candidates.min(axis=0), self.candidates.max(axis=0)
        # The candidates in units of their span, in a tree: which are near a stored pose is
        # looked up, not compared with every stored pose (N^2 over a campaign). None where a
        # joint does not move among them: then no candidate is near any pose.
        self._span = self.high - self.low
        self._candidate_tree = cKDTree(self.candidates / self._span) \
            if np.all(self._span > 0) else None
        # The parameters that the workspace can identify, and the candidates' Jacobians.
        self._jacobians, self.names, self._columns = identifiable_jacobians(
            robot, self.candidates)
        # The candidates' Jacobians stacked (3N, p), for products by BLAS, and their mean
        # information J^T J (p, p): the same at every plan.
        self._stacked = self._jacobians.reshape(-1, len(self.names))
        self._mean_information = self._stacked.T @ self._stacked / len(self._jacobians)
        # The stored poses summed last: (their count, the first and last, sum of J^T J).
        self._summed = (0, None, None)

    def jacobians(self, joints) -> np.ndarray:
        """Return the Jacobians (N, 3, p) of the identifiable parameters at ``joints``."""
        return identifiable_jacobians(self.robot, joints, self._columns)[0]

    def information(self, joints) -> np.ndarray:
        """Return the information matrix (p, p) of the prior and the poses ``joints``."""
        p = len(self.names)
        return np.eye(p) / self.config.prior_std ** 2 + \
            self._summed_information(np.asarray(joints, dtype=float).reshape(-1, len(self.low))
                                     ) / self.config.noise_std ** 2

    def _summed_information(self, joints) -> np.ndarray:
        """
        Return the sum of J^T J (p, p) over ``joints``, from the last sum where they extend it.

        The guidance plans after every stored sample on every sample stored: the poses it
        summed last are kept (their count and the last of them), so that a campaign of many
        thousand samples costs a sample's Jacobian a plan, not all of them.
        """
        p = len(self.names)
        count, ends, summed = self._summed
        if not (0 < count <= len(joints) and np.array_equal(joints[[0, count - 1]], ends)):
            count, summed = 0, np.zeros((p, p))
        for start in range(count, len(joints), SUM_CHUNK):
            stacked = self.jacobians(joints[start:start + SUM_CHUNK]).reshape(-1, p)
            summed = summed + stacked.T @ stacked
        if len(joints):
            self._summed = (len(joints), joints[[0, -1]].copy(), summed)
        return summed

    def predicted_error(self, covariance) -> float:
        """Return the predicted RMS distance error (m) at a fresh pose, given ``covariance``."""
        # mean_n tr(J_n C J_n^T), the sum of (J C) * J over the stacked rows.
        spread = np.sum((self._stacked @ covariance) * self._stacked) / len(self._jacobians)
        return float(np.sqrt(3 * self.config.noise_std ** 2 + spread))

    def guide(self, stored_joints, n_poses=None, curve=None) -> Guidance:
        """
        Return the next pose after ``stored_joints`` (N, n), its gain and the predictions.

        ``n_poses``: how many distinct poses the stored samples hold (default: N). ``curve``:
        the learning curve measured so far, {poses: :class:`~calib_ros.workflow.learning_curve.
        CurvePoint`} (without it the campaign is never "enough").
        """
        stored = np.asarray(stored_joints, dtype=float).reshape(-1, len(self.low))
        information = self.information(stored)
        covariance = np.linalg.inv(information)
        noise = self.config.noise_std
        jacobians = self._jacobians
        spread = (self._stacked @ covariance).reshape(jacobians.shape)   # J C, per candidate
        innovation = spread @ jacobians.transpose(0, 2, 1) + noise ** 2 * np.eye(3)
        # log det(M + J^T J / s^2) - log det M = log det(I + J C J^T / s^2), per candidate.
        gains = np.linalg.slogdet(innovation / noise ** 2)[1]
        if self.config.criterion == 'd-optimal':
            scores = gains
        else:
            # Adding pose k cuts mean_c tr(J_c C J_c^T) by tr(S_k^-1 J_k C G C J_k^T), with S_k
            # its innovation covariance and G the candidates' mean J^T J (rank-3 update).
            cut = (spread.reshape(self._stacked.shape) @ self._mean_information).reshape(
                spread.shape) @ spread.transpose(0, 2, 1)
            scores = np.einsum('nij,nji->n', np.linalg.inv(innovation), cut)
        if len(stored):
            near = self.near_stored(stored)
            if not near.all():   # every candidate stored already: the best of them again
                scores = np.where(near, -np.inf, scores)
        best = int(np.argmax(scores))
        chosen = self._jacobians[best]
        after = np.linalg.inv(information + chosen.T @ chosen / noise ** 2)
        now_error, after_error = self.predicted_error(covariance), self.predicted_error(after)
        n_poses = len(stored) if n_poses is None else int(n_poses)
        geometric_enough = bool(now_error - after_error < self.config.enough_fraction * now_error)
        curve_flat = is_flat(curve or {}, n_poses, self.config.curve_window)
        return Guidance(
            joints=self.candidates[best].copy(), gain=float(gains[best]),
            predicted_error_m=now_error, predicted_error_after_m=after_error,
            parameter_stds=self._stds(covariance), parameter_stds_after=self._stds(after),
            n_poses=n_poses, geometric_enough=geometric_enough, curve_flat=curve_flat,
            enough=len(stored) >= self.config.min_samples and geometric_enough and curve_flat)

    def near_stored(self, stored) -> np.ndarray:
        """Return which candidates count as a stored pose (within ``spacing`` on every joint)."""
        near = np.zeros(len(self.candidates), dtype=bool)
        if self._candidate_tree is None:
            return near
        span = self._span
        # A pose with a non-finite reading is near no candidate (no comparison holds for it),
        # and a tree cannot hold it.
        stored = stored[np.all(np.isfinite(stored), axis=1)]
        # The tree gives the pairs within a box a little wider than the test's (the scaling's
        # round-off); the test itself, in joint units, is made on those pairs alone.
        pairs = self._candidate_tree.sparse_distance_matrix(
            cKDTree(stored / span), self.config.spacing * (1 + 1e-6), p=np.inf,
            output_type='ndarray')
        candidate, pose = pairs['i'], pairs['j']
        inside = np.all(np.abs(self.candidates[candidate] - stored[pose]) <
                        self.config.spacing * span, axis=1)
        near[candidate[inside]] = True
        return near

    def _stds(self, covariance) -> dict:
        return {name: float(np.sqrt(max(covariance[i, i], 0.0)))
                for i, name in enumerate(self.names)}


def guided_plan(guide: CampaignGuide, n_poses, start=()) -> np.ndarray:
    """Return ``n_poses`` poses chosen one after another, each conditioned on those before."""
    chosen = [np.asarray(pose, dtype=float) for pose in start]
    for _ in range(n_poses):
        chosen.append(guide.guide(np.array(chosen)).joints)
    return np.array(chosen[len(start):])
