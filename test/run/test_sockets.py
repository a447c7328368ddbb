"""A simulated session opens no socket to the network: every DDS socket is bound to loopback.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` alone left every socket on 0.0.0.0 and one on the
machine's external address. This runs a real session and samples, every 50 ms, the
sockets of its processes (the domain probe and the nodes) in /proc.
"""

import ipaddress
import os
import socket
import threading
from dataclasses import dataclass
from pathlib import Path

import pytest

from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from test.helpers import descendants, node_of

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TABLES = ('udp', 'udp6', 'tcp', 'tcp6')
SAMPLE_S = 0.05


@dataclass(frozen=True)
class Bound:
    """One socket of a session process: where it listens."""

    process: str
    table: str
    address: str
    port: int


def _session_processes(log_dir: Path) -> dict[int, str]:
    """Return the session's processes below this one, each with its node name or module.

    The nodes are known by the log their output goes to, the domain probe and the node host by
    their module. One pass over /proc: a slow sample would miss the nodes of a short session.
    """
    logs = log_dir.resolve()
    processes = {}
    for pid in descendants(os.getpid()):
        name = node_of(pid, logs)
        if name is None:
            try:
                argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
            except OSError:
                continue  # gone
            name = next((a.decode() for a in argv if a.startswith(b'hvroc_ros.')), None)
        if name is not None:
            processes[pid] = name
    return processes


def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    try:
        fds = os.listdir(f'/proc/{pid}/fd')
    except OSError:
        return inodes
    for fd in fds:
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(int(target[len('socket:[') : -1]))
    return inodes


def _address(field: str) -> tuple[str, int]:
    """Decode ``/proc/net`` ``HEX_IP:HEX_PORT`` (32-bit words in host order, little endian)."""
    hex_ip, hex_port = field.split(':')
    raw = bytes.fromhex(hex_ip)
    words = b''.join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    family = socket.AF_INET if len(raw) == 4 else socket.AF_INET6
    return socket.inet_ntop(family, words), int(hex_port, 16)


def _bound_sockets() -> dict[int, tuple[str, str, int]]:
    """Return inode -> (table, local address, port) of every inet socket of this namespace."""
    sockets = {}
    for table in TABLES:
        with open(f'/proc/net/{table}') as rows:
            next(rows)
            for row in rows:
                fields = row.split()
                sockets[int(fields[9])] = (table, *_address(fields[1]))
    return sockets


def is_loopback(address: str) -> bool:
    """127.0.0.0/8, ::1 or an IPv4-mapped 127.x; 0.0.0.0 and :: listen on every interface."""
    ip = ipaddress.ip_address(address)
    mapped = getattr(ip, 'ipv4_mapped', None)
    return (mapped or ip).is_loopback


class SocketSampler(threading.Thread):
    """Collect, until stopped, every socket the session's processes hold."""

    def __init__(self, log_dir: Path) -> None:
        super().__init__(daemon=True)
        self.log_dir = log_dir
        self.seen: set[Bound] = set()
        self.processes: dict[int, str] = {}
        self._done = threading.Event()

    def run(self) -> None:
        while not self._done.is_set():
            processes = _session_processes(self.log_dir)
            self.processes.update(processes)
            bound = _bound_sockets()
            for pid, module in processes.items():
                for inode in _socket_inodes(pid) & bound.keys():
                    self.seen.add(Bound(module, *bound[inode]))
            self._done.wait(SAMPLE_S)

    def stop(self) -> None:
        self._done.set()
        self.join(timeout=10.0)


def test_address_decoding_and_loopback():
    assert _address('0100007F:1F90') == ('127.0.0.1', 8080)
    assert _address('00000000000000000000000001000000:0035') == ('::1', 53)
    assert _address('0000000000000000FFFF00000100007F:0035') == ('::ffff:127.0.0.1', 53)
    assert [is_loopback(a) for a in ('127.0.0.1', '::1', '::ffff:127.0.0.1')] == [True] * 3
    assert not any(is_loopback(a) for a in ('0.0.0.0', '::', '192.0.2.2', '239.255.0.1'))


def test_a_simulated_session_binds_loopback_only(tmp_path):
    sampler = SocketSampler(tmp_path / 'sub-P01' / 'ses-01' / 'run-01_logs')
    sampler.start()
    try:
        result = run_session(SessionSpec('P01', 'human', tmp_path, trials=4, robot=False))
    finally:
        sampler.stop()
    assert result.ok, result.summary
    modules = set(sampler.processes.values())
    assert 'hvroc_ros.run.probe' in modules and len(modules) >= 5, modules
    with_sockets = {bound.process for bound in sampler.seen}
    # Every node sampled; the probe may have ended before a sample, the node host opens none.
    assert with_sockets >= modules - {'hvroc_ros.run.probe', 'hvroc_ros.run.node_host'}, \
        with_sockets
    open_to_network = sorted(
        f'{b.process} {b.table} {b.address}:{b.port}'
        for b in sampler.seen
        if not is_loopback(b.address)
    )
    assert not open_to_network, '\n'.join(open_to_network)
