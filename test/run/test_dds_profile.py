"""Which Fast DDS profile a session's environment gets (hvroc_ros.run.dds_profile), no DDS."""

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from hvroc_ros.io.paths import config_file
from hvroc_ros.run.dds_profile import (
    DDS_CONFIG,
    INTERFACE_ENV,
    LAB_PROFILE,
    LOOPBACK_PROFILE,
    PROFILE_ENVS,
    RANGE_ENV,
    DdsConfigError,
    dds_environment,
    lab_interface,
    uses_loopback_profile,
)

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def write_config(tmp_path: Path, text: str, name: str = 'dds.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def lab(tmp_path: Path) -> Path:
    return write_config(tmp_path, 'lab_interface: 192.168.10.5\n', 'lab.yaml')


@pytest.fixture
def unset(tmp_path: Path) -> Path:
    return write_config(tmp_path, "lab_interface: ''\n", 'unset.yaml')


def test_simulated_sessions_get_the_loopback_profile(unset):
    loopback = str(config_file(LOOPBACK_PROFILE))
    expected = {**dict.fromkeys(PROFILE_ENVS, loopback), RANGE_ENV: 'SYSTEM_DEFAULT'}
    for discovery in ({RANGE_ENV: 'LOCALHOST'}, {RANGE_ENV: 'SYSTEM_DEFAULT'}, {}):
        assert dds_environment(True, discovery, config=unset) == expected
    # localhost discovery stays on this machine, with or without the simulated participant
    assert dds_environment(False, {RANGE_ENV: 'localhost'}, config=unset) == expected


def test_the_lab_profile_only_with_a_configured_interface(lab, unset):
    lab_env = {**dict.fromkeys(PROFILE_ENVS, str(config_file(LAB_PROFILE)))}
    assert dds_environment(False, {}, config=lab) == {**lab_env, INTERFACE_ENV: '192.168.10.5'}
    assert dds_environment(False, {RANGE_ENV: 'SUBNET'}, config=unset) == {}
    # a simulated session opened to the lab network (--discovery subnet) is a lab session
    assert dds_environment(True, {RANGE_ENV: 'SUBNET'}, config=lab)[INTERFACE_ENV] == (
        '192.168.10.5'
    )
    env = {INTERFACE_ENV: ' enp3s0 '}  # the environment names the interface over the file
    assert dds_environment(False, env, config=lab) == {**lab_env, INTERFACE_ENV: 'enp3s0'}
    # the shipped file names none
    assert dds_environment(False, {}, config=config_file(DDS_CONFIG)) == {}


def test_own_profile_other_middleware_and_no_discovery_are_left_alone(lab):
    for env in (
        {'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/lab.xml', RANGE_ENV: 'LOCALHOST'},
        {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/lab.xml'},
        {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp', RANGE_ENV: 'LOCALHOST'},
        {RANGE_ENV: 'OFF'},
    ):
        assert dds_environment(True, env, config=lab) == {}
        assert dds_environment(False, env, config=lab) == {}
    dynamic = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp', RANGE_ENV: 'LOCALHOST'}
    assert dds_environment(True, dynamic, config=lab)[RANGE_ENV] == 'SYSTEM_DEFAULT'


@pytest.mark.parametrize(
    ('text', 'message'),
    [
        ('lab_interface: 192.168.10\n', 'neither an IPv4 address'),
        ('lab_interface: 300.1.1.1\n', 'neither an IPv4 address'),
        ('lab_interface: eth 0\n', 'neither an IPv4 address'),
        ('lab_interface: 5\n', 'expected an IPv4 address'),
        ('interface: eth0\n', 'unknown keys'),
        ('- eth0\n', 'expected a mapping'),
        ('lab_interface: [\n', 'dds.yaml'),
    ],
)
def test_a_bad_interface_is_refused(tmp_path, text, message):
    with pytest.raises(DdsConfigError, match=message):
        dds_environment(False, {}, config=write_config(tmp_path, text))


def test_missing_config_and_bad_environment_are_refused(tmp_path, unset):
    with pytest.raises(DdsConfigError, match=r'missing\.yaml'):
        lab_interface({}, tmp_path / 'missing.yaml')
    with pytest.raises(DdsConfigError, match=INTERFACE_ENV):
        lab_interface({INTERFACE_ENV: '10.0.0.1/24'}, unset)
    # the loopback profile never reads the lab setting
    assert dds_environment(True, {}, config=tmp_path / 'missing.yaml')


def test_the_loopback_profile_binds_127_0_0_1_only():
    root = ET.parse(config_file(LOOPBACK_PROFILE)).getroot()
    udp, shm = root.findall('.//f:transport_descriptor', NS)
    assert udp.find('f:type', NS).text == 'UDPv4' and shm.find('f:type', NS).text == 'SHM'
    allowed = [i.get('name') for i in udp.findall('f:interfaces/f:allowlist/f:interface', NS)]
    assert allowed == ['127.0.0.1']
    assert int(udp.find('f:maxInitialPeersRange', NS).text) >= 16  # a session's participants
    (participant,) = root.findall('.//f:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    assert participant.find('f:rtps/f:useBuiltinTransports', NS).text == 'false'
    addresses = {a.text for a in participant.findall('.//f:locator/f:udpv4/f:address', NS)}
    assert addresses == {'127.0.0.1'}
    assert participant.find('.//f:metatrafficMulticastLocatorList', NS) is None
    # Announced every 0.5 s, which the domain probe's 1.5 s wait counts on (three periods).
    period = participant.find('f:rtps/f:builtin/f:discovery_config/f:leaseAnnouncement', NS)
    seconds = int(period.find('f:sec', NS).text) + int(period.find('f:nanosec', NS).text) / 1e9
    assert seconds == 0.5


def test_the_domain_probe_looks_shorter_only_under_the_loopback_profile(lab, unset):
    assert uses_loopback_profile(dds_environment(True, {RANGE_ENV: 'LOCALHOST'}, config=unset))
    lab_env = dds_environment(False, {}, config=lab)
    assert lab_env and not uses_loopback_profile(lab_env)
    assert not uses_loopback_profile({'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/lab.xml'})
    assert not uses_loopback_profile({})


def test_the_lab_profile_reads_the_interface_from_the_environment():
    root = ET.parse(config_file(LAB_PROFILE)).getroot()
    addresses = [a.text for a in root.findall('.//f:interfaceWhiteList/f:address', NS)]
    assert addresses == [f'${{{INTERFACE_ENV}}}']
    (participant,) = root.findall('.//f:participant', NS)
    assert participant.find('f:rtps/f:useBuiltinTransports', NS).text == 'false'
