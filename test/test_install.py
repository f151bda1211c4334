"""The colcon install space: what `ros2 run <pkg> <node>` needs in a full ROS install."""

from __future__ import annotations

import importlib
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NODES = {
    'srm_stand': ['replay_node', 'recorder_node', 'foxglove_bridge_node', 'acquire_node', 'srm'],
    'srm_analysis': ['analysis_node'],
    'srm_flight': ['flight_node'],
}


@pytest.mark.parametrize(('pkg', 'script'), [(p, s) for p, names in NODES.items() for s in names])
def test_node_is_a_console_script_under_lib_pkg(pkg: str, script: str) -> None:
    path = ROOT / 'install' / pkg / 'lib' / pkg / script
    assert path.is_file() and os.access(path, os.X_OK), f'{path} missing (ros2 run {pkg} {script})'
    target = re.search(r"'console_scripts','(\w+)'", path.read_text())
    assert target and target.group(1) == script


def test_every_node_module_has_a_main() -> None:
    for pkg, names in NODES.items():
        for name in names:
            module = importlib.import_module(f'{pkg}.{"cli" if name == "srm" else name}')
            assert callable(module.main)


def test_interfaces_are_installed_with_their_definitions() -> None:
    share = ROOT / 'install' / 'srm_interfaces' / 'share' / 'srm_interfaces' / 'msg'
    names = {p.stem for p in share.glob('*.msg')}
    assert {'SampleBlock', 'FiringInfo', 'ReplayStatus', 'Spectrum', 'InstabilityStatus',
            'InstabilityEvent', 'ResponsePrediction', 'FlightState', 'FlightSummary'} <= names
