"""The bus interface: the nodes call only what both transports provide.

The nodes derive from ``hvroc_ros.ros.bus.NodeBase``, which a type checker sees as
``BusNode``. mypy (with the repository's mypy.ini) checks every node face and the rclpy
plumbing against it, so a node that starts calling one more rclpy method fails here, not when
the in-process transport runs it. The failing case is shown with a node written for the test.
"""

import inspect
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.node import Node

from hvroc_ros.ros.bus import BusNode, Transport
from hvroc_ros.ros.inprocess import BusEndpoints
from test.test_layout import node_entry_points

REPO = Path(__file__).resolve().parents[2]


def checked_modules() -> list[str]:
    """Return the files mypy checks: every node face of setup.py, its bases and ros/."""
    faces = node_entry_points().values()
    files = [str(Path(*module.split('.')).with_suffix('.py')) for module in faces]
    return [*files, 'hvroc_ros/robot/node_base.py', 'hvroc_ros/ros']


def mypy(paths: list[str], cache: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            '-m',
            'mypy',
            '--config-file',
            'mypy.ini',
            '--cache-dir',
            str(cache),
            *paths,
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )


def members(protocol: type) -> set[str]:
    """Return the calls a protocol names (its own and its bases')."""
    names = set()
    for cls in protocol.__mro__:
        if cls in (object,) or cls.__name__ in ('Protocol', 'Generic'):
            continue
        names.update(n for n in vars(cls) if not n.startswith('_'))
    return names


def missing_transport_calls(endpoints: type) -> set[str]:
    """Return the Transport calls that ``endpoints`` does not implement itself."""
    return {name for name in members(Transport) if name not in vars(endpoints)}


def test_every_node_calls_only_the_bus_interface(tmp_path):
    result = mypy(checked_modules(), tmp_path / 'cache')
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'no issues found' in result.stdout
    assert len(checked_modules()) == len(node_entry_points()) + 2  # the faces and the bases


def test_a_node_calling_a_method_the_bus_lacks_fails_the_check(tmp_path):
    probe = tmp_path / 'probe_node.py'
    probe.write_text(
        'from hvroc_ros.ros.bus import NodeBase\n'
        '\n'
        '\n'
        'class ProbeNode(NodeBase):\n'
        '    def __init__(self) -> None:\n'
        "        super().__init__('probe')\n"
        "        self.count_subscribers('/hvroc/state')\n"
    )
    result = mypy([str(probe)], tmp_path / 'cache')
    assert result.returncode == 1, result.stdout + result.stderr
    assert '"ProbeNode" has no attribute "count_subscribers"' in result.stdout
    # and rclpy itself has it: the check is about the interface, not about rclpy
    assert hasattr(Node, 'count_subscribers')


def test_the_in_process_endpoints_implement_every_transport_call():
    assert not missing_transport_calls(BusEndpoints)
    assert 'destroy_subscription' in members(Transport)


def test_a_transport_call_the_bus_does_not_implement_is_reported():
    class PartialEndpoints:
        def create_publisher(self) -> None: ...

    missing = missing_transport_calls(PartialEndpoints)
    assert 'create_subscription' in missing and 'create_publisher' not in missing


@pytest.mark.parametrize('name', sorted(members(BusNode)))
def test_rclpy_node_has_every_call_of_the_interface(name):
    assert hasattr(Node, name), f'rclpy Node has no {name}'
    if name != 'context':
        assert inspect.isfunction(getattr(Node, name))
