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
Every source file carries the Apache-2.0 header.

ament_copyright is not on PyPI, so this test checks the header itself, on every machine.
"""

from pathlib import Path
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEADER = (Path(__file__).resolve().parent / 'copyright_header.txt').read_text(encoding='utf-8')


def _source_files():
    listed = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard'],
                            cwd=ROOT, capture_output=True, text=True, check=False)
    if listed.returncode == 0:
        names = listed.stdout.split()
    else:  # not a checkout (an sdist): every file below the root
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob('*') if p.is_file()]
    return sorted(ROOT / name for name in names
                  if name.endswith('.py') and (ROOT / name).exists())


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    files = _source_files()
    assert files, 'no Python sources found'
    missing = [str(path.relative_to(ROOT)) for path in files
               if not path.read_text(encoding='utf-8').startswith(HEADER)]
    assert not missing, 'files without the Apache-2.0 header:\n' + '\n'.join(missing)
    assert (ROOT / 'LICENSE').read_text(encoding='utf-8').lstrip().startswith('Apache License')
