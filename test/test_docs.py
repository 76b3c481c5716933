# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The documents: links that lead somewhere, and a CLI reference that is the parser's."""

import argparse
from pathlib import Path
import re

from calib_ros.cli.parser import build_parser, settings_reference
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = sorted([ROOT / 'README.md', ROOT / 'bench' / 'README.md', ROOT / 'bags' / 'README.md',
                    *(ROOT / 'docs').glob('*.md'), *(ROOT / 'msg_docs').glob('*.md')])
LINK = re.compile(r'\]\(([^)\s]+)\)')


def _headings(path) -> set:
    """Return the GitHub anchors of ``path``'s headings."""
    anchors = set()
    for line in path.read_text(encoding='utf-8').splitlines():
        if line.startswith('#'):
            title = line.lstrip('#').strip().lower()
            anchors.add(re.sub(r'[^a-z0-9 _-]', '', title).replace(' ', '-'))
    return anchors


@pytest.mark.parametrize('document', DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_leads_to_a_file_and_heading_that_exist(document):
    broken = []
    for target in LINK.findall(document.read_text(encoding='utf-8')):
        if target.startswith(('http://', 'https://', 'mailto:')):
            continue
        path, _, anchor = target.partition('#')
        resolved = (document.parent / path).resolve() if path else document
        if not resolved.exists():
            broken.append(target)
        elif anchor and resolved.suffix == '.md' and anchor not in _headings(resolved):
            broken.append(target)
    assert not broken, broken


def _commands(parser):
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


def test_the_cli_reference_names_every_command_and_option_of_the_parser():
    reference = (ROOT / 'docs' / 'cli.md').read_text(encoding='utf-8')
    missing = []
    for name, command in _commands(build_parser()).items():
        if f'| `{name}' not in reference:
            missing.append(name)
        for action in command._actions:
            for option in action.option_strings:
                if option.startswith('--') and option != '--help' and option not in reference:
                    missing.append(f'{name} {option}')
    assert not missing, missing


def test_the_cli_references_settings_table_is_the_settings_table():
    reference = (ROOT / 'docs' / 'cli.md').read_text(encoding='utf-8')
    assert settings_reference() in reference, settings_reference()


def test_the_readme_is_short_and_starts_with_its_two_commands():
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert readme.count('\n') <= 200
    first = readme.split('```bash\n', 1)[1].split('```', 1)[0].splitlines()
    assert [line.split()[0] for line in first] == ['./scripts/demo', './scripts/test']
