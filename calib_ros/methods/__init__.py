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

Estimators in scikit-learn's manner (fit, predict, to and from dict; :mod:`.contract`), their
optimizers and stages (ELGA, RELM, least squares, Adjoint regressions, residual stages), the
pose folds and stage CV every method uses (:mod:`.selection`), the settings table
(:mod:`.settings`) and the registry by name (:mod:`.registry`).
"""
