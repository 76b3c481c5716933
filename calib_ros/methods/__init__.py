# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration methods and what they share.

Estimators in scikit-learn's manner (fit, predict, to and from dict; :mod:`.contract`), and
the spec of each method beside its estimator (:mod:`.spec`): :mod:`.rigid`, :mod:`.elga_relm`
(Method A), :mod:`.least_squares` (the estimators of :mod:`.roof_bolter_lm` and
:mod:`.serial_lm`), :mod:`.adjoint` (Method B) and :mod:`.auto`. Below them their optimizers
and stages (:mod:`.elga`, :mod:`.relm`, :mod:`.lm`, :mod:`.constant_errors` with
:mod:`.identifiability`, :mod:`.residual`, :mod:`.penalized`), the pose folds every CV uses
(:mod:`.selection`) and the serial arms' stage gate (:mod:`.stage_cv`). Above them the specs
collected (:mod:`.catalog`, where a method is registered), by name (:mod:`.registry`) and
their settings in one table (:mod:`.settings`).
"""
