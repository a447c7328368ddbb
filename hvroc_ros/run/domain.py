"""The session's DDS domain: looked at before anything starts, chosen free for simulated runs.

Two sessions on one domain hear each other's topics and corrupt both bags. So a simulated
session without an explicit ``ROS_DOMAIN_ID`` takes a domain no other session holds (a lock file
per domain, held for the run) and that shows no participant, and every session looks at its
domain before it starts a node: any endpoint on a contract topic that is not the session's own
refuses the session before anything is recorded.
"""

import contextlib
import fcntl
import json
import select
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.graph import NODE_NAMES, Mode, foreign_endpoints, problem_summary
from hvroc_ros.io.files import open_private
from hvroc_ros.run.dds_profile import uses_loopback_profile

DOMAIN_ENV = 'ROS_DOMAIN_ID'
# 0 is every lab's default; above 101 Fast DDS's ports reach Linux's ephemeral range.
FREE_DOMAINS = range(1, 102)
# A participant learns of the others from their periodic announcements: every 3 s by Fast DDS's
# default (a 1 s probe saw a random subset of a running session's nodes), every 0.5 s under the
# shipped loopback profile, which every simulated session on this machine uses (three periods).
PROBE_WAIT_S = 3.5
LOOPBACK_PROBE_WAIT_S = 1.5
PROBE_TIMEOUT_S = 30.0
# The probe's first line: it has joined the domain and listens for the others' announcements.
LISTENING = 'listening'


class DomainError(HvrocError, RuntimeError):
    """The domain holds another session's endpoints, or no domain is free."""


def probe(
    domain: str | None, env: dict[str, str], listening: Callable[[], None] = lambda: None
) -> dict:
    """Return what ``domain`` holds (:mod:`hvroc_ros.run.probe`'s JSON).

    Looks for :data:`LOOPBACK_PROBE_WAIT_S` under the shipped loopback profile, else for
    :data:`PROBE_WAIT_S`. A graph the probe missed still meets the sim's own start-up check,
    which refuses a foreign endpoint on a contract topic before the first step.

    ``listening`` is called once the probe has joined the domain and only waits: the runner then
    starts the session's node processes, whose imports would otherwise slow the probe's own.

    Raises
    ------
    DomainError
        If the probe failed.
    subprocess.TimeoutExpired
        If it did not answer within :data:`PROBE_TIMEOUT_S`.
    """
    wait_s = LOOPBACK_PROBE_WAIT_S if uses_loopback_profile(env) else PROBE_WAIT_S
    probe_env = dict(env)
    if domain is not None:
        probe_env[DOMAIN_ENV] = domain
    process = subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros.run.probe', str(wait_s)],
        env=probe_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        joined, _, _ = select.select([process.stdout], [], [], PROBE_TIMEOUT_S)
        if joined and process.stdout.readline().strip() == LISTENING:  # type: ignore[union-attr]
            listening()
        out, err = process.communicate(timeout=PROBE_TIMEOUT_S)
    except BaseException:
        process.kill()
        process.communicate()
        raise
    lines = out.strip().splitlines()
    if process.returncode != 0 or not lines:
        raise DomainError(f'could not look at DDS domain {domain}: {err.strip()[-300:]}')
    return json.loads(lines[-1])


def check_domain_free(mode: Mode, seen: dict, domain: str) -> None:
    """Raise DomainError naming each foreign endpoint (topic and node) seen on the domain."""
    topics = {topic: tuple(ends) for topic, ends in seen['topics'].items()}
    problems = foreign_endpoints(mode, topics, ours=())
    # A session's node is named before its endpoints are all known: a name alone suffices.
    problems += [
        f'node {name!r} of another session' for name in seen['nodes'] if name in NODE_NAMES
    ]
    if problems:
        raise DomainError(
            f'ROS_DOMAIN_ID={domain} is in use by another graph, refusing to start: '
            f'{problem_summary(problems)}'
        )


def _lock_path(domain: int) -> Path:
    return Path(tempfile.gettempdir()) / f'hvroc_ros-domain-{domain}.lock'


def hold_domain(domain: int) -> IO[Any] | None:
    """Take ``domain``'s lock for as long as the returned stream stays open.

    Sessions that choose their domain skip a held one, so holding it keeps them off a domain that
    is used without one (a graph started by hand, a robot's driver, another test run). Returns
    None if another process holds it.
    """
    lock = open_private(_lock_path(domain), 'a')
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return None
    return lock


@contextlib.contextmanager
def session_domain(
    mode: Mode, env: dict[str, str], *, choose: bool, listening: Callable[[], None] = lambda: None
) -> Iterator[str]:
    """Hold the session's domain for the run; sets ``env['ROS_DOMAIN_ID']``; yields it.

    Parameters
    ----------
    mode : Mode
        The session's graph (which endpoints outside it are expected).
    env : dict
        The nodes' environment; an explicit ``ROS_DOMAIN_ID`` there is used as it is.
    choose : bool
        Without an explicit domain, take a free one (simulated sessions); else the default.
    listening : callable
        Called when a probe has joined its domain and only waits (:func:`probe`), once per probe.

    Raises
    ------
    DomainError
        The domain holds a foreign endpoint, or no domain in :data:`FREE_DOMAINS` is free.
    """
    explicit = env.get(DOMAIN_ENV)
    if explicit or not choose:
        domain = explicit or '0'
        check_domain_free(mode, probe(explicit, env, listening), domain)
        yield domain
        return
    for candidate in FREE_DOMAINS:
        lock = hold_domain(candidate)
        if lock is None:
            continue  # another hvroc session holds it
        with lock:
            if probe(str(candidate), env, listening)['nodes']:
                continue
            env[DOMAIN_ENV] = str(candidate)
            yield str(candidate)
            return
    raise DomainError(f'no free DDS domain in {FREE_DOMAINS.start}..{FREE_DOMAINS.stop - 1}')
