"""Which network interfaces the session's DDS binds: loopback for simulated sessions, else the lab.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` limits whom a participant discovers, not where its
sockets listen: with it, Fast DDS still binds every socket on 0.0.0.0 and one on the machine's
external address, open to the network. A Fast DDS profile restricts the transports instead:

- ``config/fastdds_loopback.xml``: UDPv4 on 127.0.0.1 only plus shared memory, discovery by
  initial peers on 127.0.0.1 (no multicast). It is used with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``, because with ``LOCALHOST`` rmw_fastrtps adds a
  UDPv4 transport of its own that binds 0.0.0.0 and the external address again.
- ``config/fastdds_lab.xml``: UDPv4 on the lab interface only (``lab_interface`` of
  ``config/dds.yaml``, or ``$HVROC_DDS_INTERFACE``) plus shared memory, multicast discovery kept.
  Without a configured interface the lab keeps Fast DDS's defaults.

The functions here only compute environment variables; the runner adds them to the nodes' (and
the domain probe's) environment.
"""

import ipaddress
import re
from collections.abc import Mapping
from pathlib import Path

import yaml

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.paths import config_file

LOOPBACK_PROFILE = 'fastdds_loopback.xml'
LAB_PROFILE = 'fastdds_lab.xml'
DDS_CONFIG = 'dds.yaml'
# Fast DDS 2.x reads the first, 3.x the second; both are set so that an upgrade keeps the profile.
PROFILE_ENVS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
INTERFACE_ENV = 'HVROC_DDS_INTERFACE'  # read by fastdds_lab.xml (${HVROC_DDS_INTERFACE})
RANGE_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
RMW_ENV = 'RMW_IMPLEMENTATION'
_INTERFACE_NAME = re.compile(r'[A-Za-z0-9_.:@-]{1,15}')  # Linux IFNAMSIZ - 1
_NUMERIC = re.compile(r'[0-9.]+')  # a mistyped address, not a name


class DdsConfigError(HvrocError, ValueError):
    """``config/dds.yaml`` (or ``$HVROC_DDS_INTERFACE``) does not name an interface."""


def check_interface(value: object, source: str) -> str:
    """Return ``value`` stripped if it is an IPv4 address or an interface name, '' if empty."""
    if value is None:
        return ''
    if not isinstance(value, str):
        raise DdsConfigError(f'{source}: expected an IPv4 address or interface name: {value!r}')
    value = value.strip()
    if not value:
        return ''
    try:
        ipaddress.IPv4Address(value)
    except ValueError:
        if not _INTERFACE_NAME.fullmatch(value) or _NUMERIC.fullmatch(value):
            raise DdsConfigError(
                f'{source}: {value!r} is neither an IPv4 address nor an interface name'
            ) from None
    return value


def lab_interface(env: Mapping[str, str], config: Path | None = None) -> str:
    """Return the lab interface (``$HVROC_DDS_INTERFACE``, else ``config/dds.yaml``), or ''."""
    if env.get(INTERFACE_ENV, '').strip():
        return check_interface(env[INTERFACE_ENV], f'${INTERFACE_ENV}')
    path = config if config is not None else config_file(DDS_CONFIG)
    try:
        document = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise DdsConfigError(f'{path}: {error}') from None
    if not isinstance(document, dict):
        raise DdsConfigError(f'{path}: expected a mapping with lab_interface')
    unknown = set(document) - {'lab_interface'}
    if unknown:
        raise DdsConfigError(f'{path}: unknown keys {sorted(unknown)} (expected lab_interface)')
    return check_interface(document.get('lab_interface'), f'{path}: lab_interface')


def uses_loopback_profile(env: Mapping[str, str]) -> bool:
    """Whether ``env`` gives Fast DDS the shipped loopback profile (every socket on 127.0.0.1)."""
    path = str(config_file(LOOPBACK_PROFILE))
    return any(env.get(name) == path for name in PROFILE_ENVS)


def dds_environment(
    simulated: bool, env: Mapping[str, str], *, config: Path | None = None
) -> dict[str, str]:
    """Return the environment variables to add so that DDS binds only the session's interfaces.

    Parameters
    ----------
    simulated : bool
        A simulated participant (the runner's ``spec.sim_human``): every node on this machine.
    env : mapping
        The nodes' environment so far, after the discovery range was chosen.
    config : Path, optional
        The DDS settings file (default: the shipped ``config/dds.yaml``).

    Returns
    -------
    dict
        Loopback profile (and ``SYSTEM_DEFAULT`` range) when the session stays on this machine:
        ``LOCALHOST`` discovery, or a simulated session not opened with ``SUBNET``. Lab profile
        (and its interface) for the rest when an interface is configured. Nothing when the
        environment names a profile of its own or another middleware, when discovery is ``OFF``,
        or for the lab without a configured interface.

    Raises
    ------
    DdsConfigError
        A malformed ``config/dds.yaml`` or ``$HVROC_DDS_INTERFACE`` (only read for the lab).
    """
    if any(env.get(name) for name in PROFILE_ENVS):
        return {}  # the operator's own profile wins
    if not env.get(RMW_ENV, 'rmw_fastrtps_cpp').startswith('rmw_fastrtps'):
        return {}  # the profiles are Fast DDS's
    discovery = env.get(RANGE_ENV, '').strip().upper()
    if discovery == 'OFF':
        return {}
    if discovery == 'LOCALHOST' or (simulated and discovery != 'SUBNET'):
        path = str(config_file(LOOPBACK_PROFILE))
        return {**dict.fromkeys(PROFILE_ENVS, path), RANGE_ENV: 'SYSTEM_DEFAULT'}
    interface = lab_interface(env, config)
    if not interface:
        return {}
    path = str(config_file(LAB_PROFILE))
    return {**dict.fromkeys(PROFILE_ENVS, path), INTERFACE_ENV: interface}
