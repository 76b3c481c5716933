# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Every source file starts with its copyright and the SPDX identifier of its license, Apache-2.0.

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
    assert not missing, 'files without the copyright and SPDX header:\n' + '\n'.join(missing)
    assert (ROOT / 'LICENSE').read_text(encoding='utf-8').lstrip().startswith('Apache License')
