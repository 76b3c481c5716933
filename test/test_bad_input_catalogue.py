# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""msg_docs/bad_input.md names a real test for every row, and every reason it lists exists."""

import ast
from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[1]
CATALOGUE = ROOT / 'msg_docs' / 'bad_input.md'


def _rows():
    for line in CATALOGUE.read_text(encoding='utf-8').splitlines():
        cells = [cell.strip() for cell in line.strip('|').split('|')]
        if len(cells) == 4 and cells[3].startswith('`test_'):
            yield cells


def _test_names(path):
    tree = ast.parse(path.read_text(encoding='utf-8'))
    return {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}


def test_every_row_names_an_existing_test():
    rows = list(_rows())
    assert len(rows) >= 30
    for _, _, _, test in rows:
        file, name = test.strip('`').split('::')
        assert name in _test_names(ROOT / 'test' / file), test


def test_every_counted_reason_is_one_the_code_produces():
    sources = ''.join(path.read_text(encoding='utf-8')
                      for path in (ROOT / 'calib_ros').rglob('*.py'))
    for _, _, counted, _ in _rows():
        for reason in re.findall(r'`(?:<topic>:|joint_states:|tracker/points:|store_failed:|'
                                 r'refused:)?([a-z_]+)`', counted):
            # Missed dwells are counted as f'dwell_missed_{reason}'.
            literal = reason.removeprefix('dwell_missed_')
            assert f"'{literal}'" in sources, reason
