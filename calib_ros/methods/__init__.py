# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration methods and what they share.

Estimators in scikit-learn's manner (fit, predict, to and from dict; :mod:`.contract`), one
module each: :mod:`.rigid`, :mod:`.elga_relm` (Method A), :mod:`.roof_bolter_lm`,
:mod:`.serial_lm`, :mod:`.adjoint` (Method B) and :mod:`.auto`. Below them their optimizers
and stages (:mod:`.elga`, :mod:`.relm`, :mod:`.lm`, :mod:`.constant_errors` with
:mod:`.identifiability`, :mod:`.residual`, :mod:`.penalized`), the pose folds every CV uses
(:mod:`.selection`) and the serial arms' stage gate (:mod:`.stage_cv`). Beside them the
settings table (:mod:`.settings`) and the registry by name (:mod:`.registry`).
"""
