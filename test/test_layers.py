# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The layout's contracts: layers, no ROS or matplotlib below their layers, no import circle."""

from pathlib import Path

import grimp
from importlinter.cli import lint_imports
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_linter_contracts_are_kept(monkeypatch):
    monkeypatch.chdir(ROOT)   # lint-imports reads .importlinter where it runs
    assert lint_imports(config_filename=str(ROOT / '.importlinter')) == 0


def test_no_module_imports_itself_through_others():
    graph = grimp.build_graph('calib_ros')
    circles = [(module, graph.find_shortest_chain(importer=imported, imported=module))
               for module in sorted(graph.modules)
               for imported in graph.find_modules_directly_imported_by(module)
               if graph.find_shortest_chain(importer=imported, imported=module)]
    assert not circles, circles


@pytest.mark.parametrize('layer', ['kinematics', 'methods', 'sim', 'workflow', 'bags',
                                   'reporting', 'ros'])
def test_each_layer_is_a_package_with_a_docstring(layer):
    init = ROOT / 'calib_ros' / layer / '__init__.py'
    assert '"""' in init.read_text(encoding='utf-8'), init
