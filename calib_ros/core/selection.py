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

"""Choosing between fitted candidates by their errors on poses they did not see."""

import numpy as np


#: A candidate is clearly better than a reference when the paired t statistic of their
#: per-pose (or per-fold) squared errors is below minus this: about a 2.5 % chance that a
#: candidate no better on average is taken, and one pose alone (t of about -1) never is.
CLEARLY_BETTER_T = 2.0


def clearly_better(candidate, reference, threshold=CLEARLY_BETTER_T) -> bool:
    """Return whether paired errors ``candidate`` (k,) are lower than ``reference``'s."""
    difference = np.asarray(candidate, dtype=float) - np.asarray(reference, dtype=float)
    if difference.size < 3:
        return False
    spread = float(np.std(difference, ddof=1))
    if spread == 0.0:
        return bool(np.mean(difference) < 0.0)
    return bool(float(np.mean(difference)) / (spread / np.sqrt(difference.size)) < -threshold)
