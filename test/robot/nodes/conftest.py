"""Fixtures for the robot node tests: real rclpy nodes over real DDS, no mocks.

In-process tests share one executor driven from the test thread (as test/nodes does); the chain
tests start iiwa_sim and iiwa_admittance_bridge as processes, the way the session runner does.
``ROS_DOMAIN_ID`` and localhost discovery come from test/conftest.py and are inherited.
"""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from hvroc_ros import graph
from test.ros_fixtures import ros, settle  # noqa: F401 (fixtures for this folder)

ROSOUT_QOS = QoSProfile(
    depth=1000,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)
ERROR = 40
STOP_TIMEOUT_S = 10.0


def overrides(**values: object) -> list[Parameter]:
    """Parameter overrides for a node under test."""
    return [Parameter(name, value=value) for name, value in values.items()]


class LogProbe(Node):
    """Collects /rosout."""

    def __init__(self, name: str = 'test_log_probe') -> None:
        super().__init__(name)
        self.logs: list[tuple[str, int, str]] = []
        self.create_subscription(
            Log, '/rosout', lambda m: self.logs.append((m.name, m.level, m.msg)), ROSOUT_QOS
        )

    def messages(self, node: str, level: int = ERROR) -> list[str]:
        return [msg for name, lvl, msg in self.logs if name == node and lvl >= level]


class NodeProcesses:
    """Node processes started like the runner does (``python -m``, a params file), by pid."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, module: str, params: dict[str, dict]) -> Path:
        path = self.directory / f'{module}_params.yaml'
        path.write_text(
            yaml.safe_dump({key: {'ros__parameters': values} for key, values in params.items()})
        )
        log = open(self.directory / f'{module}.log', 'w')
        self.procs[module] = subprocess.Popen(
            [
                sys.executable,
                '-m',
                graph.node(module).module,
                '--ros-args',
                '--params-file',
                str(path),
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        return path

    def log(self, module: str) -> str:
        return (self.directory / f'{module}.log').read_text()

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs.values())

    def stop(self) -> dict[str, int]:
        """SIGINT each process, then SIGKILL whatever is left after the timeout."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return {name: proc.returncode for name, proc in self.procs.items()}


@pytest.fixture
def processes(tmp_path):
    launched = NodeProcesses(tmp_path)
    try:
        yield launched
    finally:
        launched.stop()
