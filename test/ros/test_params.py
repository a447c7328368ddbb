"""Parameters: every spec has its one default in config/session.yaml, within range; descriptors
carry description and range; rclpy refuses out-of-range overrides."""

import importlib

import pytest
import yaml
from rclpy.exceptions import InvalidParameterValueException

from hvroc_ros.graph import EMULATOR
from hvroc_ros.graph import NODES as GRAPH_NODES
from hvroc_ros.io.node_config import SHARED_KEY, node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.sim.node import MassDamperSim
from test.ros.conftest import overrides

# The robot nodes take their defaults from config/robot.yaml (test/robot_nodes).
NODES = tuple(
    importlib.import_module(node.module) for node in GRAPH_NODES
    if 'iiwa' not in node.name and node.name != EMULATOR
)


@pytest.mark.parametrize('module', NODES, ids=lambda m: m.NODE_NAME)
def test_every_parameter_has_one_default_in_range(module):
    defaults = node_defaults(module.NODE_NAME)
    for spec in module.PARAMETERS:
        assert spec.name in defaults, f'{module.NODE_NAME}.{spec.name} has no default'
        value = defaults[spec.name]
        assert '[' in spec.description or isinstance(value, bool | str | list), (
            f'{spec.name}: numeric parameters state their unit'
        )
        if spec.low is not None:
            assert spec.low <= value <= spec.high, f'{spec.name} = {value} out of range'
        if spec.choices:
            assert value in spec.choices


def test_config_has_no_stray_keys():
    document = yaml.safe_load(config_file('session.yaml').read_text())
    declared = {m.NODE_NAME: {s.name for s in m.PARAMETERS} for m in NODES}
    shared = set(document[SHARED_KEY]['ros__parameters'])
    for key, block in document.items():
        if key == SHARED_KEY:
            continue
        name = key.removeprefix('/**/')
        assert name in declared, f'{key}: no such node'
        stray = set(block['ros__parameters']) - declared[name]
        assert not stray, f'{key}: undeclared {sorted(stray)}'
        assert not (set(block['ros__parameters']) & shared), f'{key} repeats a shared default'
    used = set().union(*declared.values())
    assert shared <= used


@pytest.mark.ros
def test_descriptors_and_range_enforcement(ros):
    _, add = ros
    node = add(MassDamperSim())
    descriptor = node.describe_parameter('mass')
    assert descriptor.description == 'Simulated mass m [kg]'
    assert descriptor.floating_point_range[0].from_value == pytest.approx(1e-3)
    assert descriptor.read_only
    assert node.get_parameter('mass').value == 50.0
    with pytest.raises(InvalidParameterValueException):
        MassDamperSim(parameter_overrides=overrides(mass=-1.0))
    with pytest.raises(ValueError, match='lockstep_inputs'):
        MassDamperSim(parameter_overrides=overrides(lockstep_inputs=['robot']))
