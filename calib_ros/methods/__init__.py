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
