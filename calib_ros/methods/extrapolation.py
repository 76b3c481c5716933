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

"""How far a learned correction may be trusted: the training inputs' range, and a fade."""

import numpy as np

#: Beyond the training inputs' range, a learned correction fades to zero over this share of
#: the range: it is not trusted where no training pose was.
FADE_FRACTION = 0.1


def range_weight(inputs, low, high, fade=FADE_FRACTION) -> np.ndarray:
    """
    Return weights (N,) of inputs (N, d): 1 within [low, high] on every input, else less.

    The weight falls linearly to 0 once any input is ``fade`` of its range outside it.
    """
    span = np.maximum(np.asarray(high) - np.asarray(low), 1e-12)
    excess = np.maximum(np.asarray(low) - inputs, inputs - np.asarray(high)) / span
    return np.clip(1.0 - np.max(np.maximum(excess, 0.0), axis=1) / fade, 0.0, 1.0)
