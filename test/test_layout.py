"""The design card's split: plain modules never import rclpy; nodes are thin files of their own."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PLAIN = sorted(p for p in SRC.glob('srm_*/srm_*/**/*.py') if not p.name.endswith('_node.py'))


def _imported(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name.split('.')[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split('.')[0])
    return names


@pytest.mark.parametrize('path', PLAIN, ids=lambda p: str(p.relative_to(SRC)))
def test_plain_module_does_not_import_rclpy(path: Path) -> None:
    assert 'rclpy' not in _imported(path)


def test_there_are_plain_modules_and_nodes() -> None:
    assert len(PLAIN) > 20
    nodes = sorted(p.name for p in SRC.glob('srm_*/srm_*/*_node.py'))
    assert nodes == ['acquire_node.py', 'analysis_node.py', 'base_node.py', 'flight_node.py',
                     'foxglove_bridge_node.py', 'recorder_node.py', 'replay_node.py']
