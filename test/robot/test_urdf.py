"""The shipped iiwa14 URDF against the KUKA datasheet and reference values computed with Pinocchio.

lbr_description style: the published numbers are data in their source units (kg, m, degrees,
deg/s, Nm), converted only at comparison time; every failure states expected, found, unit, joint.
"""

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.model import (
    IIWA14_EE_FRAME,
    find_urdf,
    flange_jacobian,
    flange_placement,
    load_iiwa14,
    load_urdf,
)

TOLERANCE = 1e-9  # the URDF stores the degree conversions with 17 significant digits


@dataclasses.dataclass(frozen=True)
class LBRSpecification:
    """Datasheet values of one LBR model, in the units printed by KUKA."""

    name: str
    kuka_id: str
    mass: float  # kg
    position_limits: tuple[float, ...]  # deg, symmetric +-
    velocity_limits: tuple[float, ...]  # deg/s
    max_torques: tuple[float, ...]  # Nm
    flange_height: float  # m above the link_0 origin at q = 0

    def __post_init__(self):
        for field in ('position_limits', 'velocity_limits', 'max_torques'):
            assert len(getattr(self, field)) == 7, f'{self.name}: {field} needs 7 joints'


# KUKA LBR iiwa 14 R820, KUKA id AR7607 (xpert.kuka.com via lbr_description/test/
# lbr_model_specifications.py; torques from the KUKA brochure table in the drake
# iiwa_description README; flange height = 0.36 + 0.42 + 0.40 + 0.126 m, the DH d-values of
# KST-Kuka-Sunrise-Toolbox's constDhDataOf14R820.m).
IIWA14 = LBRSpecification(
    name='iiwa14',
    kuka_id='AR7607',
    mass=29.9,
    position_limits=(170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0),
    velocity_limits=(85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0),
    max_torques=(320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0),
    flange_height=1.306,
)
JOINTS = tuple(range(7))

# Computed with Pinocchio 4.1 (frame lbr_link_ee, LOCAL_WORLD_ALIGNED) on a URDF generated from
# lbr_description's iiwa14 tables, independently of this package:
# pose [deg] -> flange position [m], singular values of J, gravity torques A2 and A4 [Nm].
NOTES_POSES = (
    (
        (0, 30, 0, -60, 0, 90, 0),
        (0.610, 0.0, 0.598),
        (1.83, 1.80, 1.07, 0.48, 0.41, 0.16),
        (-43.98, 18.56),
    ),
    (
        (0, 45, 0, -90, 0, 45, 0),
        (0.580, 0.0, 0.248),
        (1.84, 1.81, 1.08, 0.40, 0.36, 0.23),
        (-49.07, 13.12),
    ),
)


@pytest.fixture(scope='module')
def robot():
    return load_iiwa14()


def test_urdf_is_found_in_the_source_tree():
    path = find_urdf()
    assert path.name == 'iiwa14.urdf'
    assert path.parent.name == 'urdf'
    assert path.is_file()


def test_urdf_is_found_in_the_installed_share(tmp_path, monkeypatch):
    (tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'hvroc_ros').touch()
    (tmp_path / 'share' / 'hvroc_ros' / 'urdf').mkdir(parents=True)
    installed = tmp_path / 'share' / 'hvroc_ros' / 'urdf' / 'installed_only.urdf'
    installed.write_text('<robot name="x"/>')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert find_urdf('installed_only.urdf') == installed


def test_missing_urdf_names_the_places_searched():
    with pytest.raises(FileNotFoundError, match='searched'):
        find_urdf('no_such_robot.urdf')


def test_joint_and_frame_names_follow_lbr(robot):
    assert robot.joint_names == tuple(f'lbr_A{i}' for i in range(1, 8))
    assert robot.ee_frame == IIWA14_EE_FRAME == 'lbr_link_ee'
    assert (robot.nq, robot.nv) == (7, 7)


def test_total_mass(robot):
    urdf_mass = sum(
        float(mass.get('value')) for mass in ET.parse(robot.urdf_path).getroot().iter('mass')
    )
    model_mass = sum(inertia.mass for inertia in robot.model.inertias)  # universe holds link_0
    for source, found in (('URDF <mass> sum', urdf_mass), ('Pinocchio model', model_mass)):
        assert math.isclose(found, IIWA14.mass, abs_tol=1e-6), (
            f'{source}: expected total mass {IIWA14.mass} kg, found {found} kg '
            f'({IIWA14.name}, {IIWA14.kuka_id})'
        )


def test_flange_height_at_zero(robot):
    position = flange_placement(robot, robot.create_data(), np.zeros(7)).translation
    expected = (0.0, 0.0, IIWA14.flange_height)
    assert np.allclose(position, expected, atol=TOLERANCE), (
        f'expected flange position {expected} m at q = 0, found {position} m'
    )


@pytest.mark.parametrize('joint', JOINTS)
def test_position_limits(robot, joint):
    limit_deg = IIWA14.position_limits[joint]
    for bound, expected_deg, found in (
        ('minimum', -limit_deg, robot.q_min[joint]),
        ('maximum', limit_deg, robot.q_max[joint]),
    ):
        assert math.isclose(found, math.radians(expected_deg), abs_tol=TOLERANCE), (
            f'{robot.joint_names[joint]}: expected {bound} joint position {expected_deg} deg, '
            f'found {math.degrees(found)} deg'
        )


@pytest.mark.parametrize('joint', JOINTS)
def test_velocity_limits(robot, joint):
    expected = math.radians(IIWA14.velocity_limits[joint])
    found = robot.v_max[joint]
    assert math.isclose(found, expected, abs_tol=TOLERANCE), (
        f'{robot.joint_names[joint]}: expected velocity limit {IIWA14.velocity_limits[joint]} '
        f'deg/s, found {math.degrees(found)} deg/s'
    )


@pytest.mark.parametrize('joint', JOINTS)
def test_effort_limits_are_the_datasheet_torques(robot, joint):
    found = robot.effort_max[joint]
    assert math.isclose(found, IIWA14.max_torques[joint], abs_tol=TOLERANCE), (
        f'{robot.joint_names[joint]}: expected effort limit {IIWA14.max_torques[joint]} Nm, '
        f'found {found} Nm'
    )


@pytest.mark.parametrize(('q_deg', 'position', 'singular_values', 'gravity'), NOTES_POSES)
def test_kinematics_and_gravity_match_pinocchio_reference(
    robot, q_deg, position, singular_values, gravity
):
    data = robot.create_data()
    q = np.radians(q_deg)
    found_sv = np.linalg.svd(flange_jacobian(robot, data, q), compute_uv=False)
    found_position = data.oMf[robot.ee_frame_id].translation
    found_gravity = pin.computeGeneralizedGravity(robot.model, data, q)[[1, 3]]
    assert np.allclose(found_position, position, atol=5e-4), (
        f'q = {q_deg} deg: expected flange at {position} m, found {found_position} m'
    )
    assert np.allclose(found_sv, singular_values, atol=5e-3), (
        f'q = {q_deg} deg: expected singular values {singular_values}, found {found_sv}'
    )
    assert np.allclose(found_gravity, gravity, atol=5e-3), (
        f'q = {q_deg} deg: expected gravity torques A2, A4 {gravity} Nm, found {found_gravity} Nm'
    )


def test_model_is_frozen_and_its_limits_read_only(robot):
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.ee_frame_id = 0
    with pytest.raises(ValueError, match='read-only'):
        robot.q_max[0] = 0.0


def test_load_urdf_rejects_unknown_names(robot):
    with pytest.raises(ParameterError, match="no frame 'tool0'"):
        load_urdf(robot.urdf_path, 'tool0')
    with pytest.raises(ParameterError, match='unknown joints'):
        load_urdf(robot.urdf_path, IIWA14_EE_FRAME, locked_joints=('lbr_A8',))
    with pytest.raises(ParameterError, match='outside the position limits'):
        load_urdf(robot.urdf_path, IIWA14_EE_FRAME, q_start=np.full(7, 3.1))
    with pytest.raises(FileNotFoundError, match='URDF file not found'):
        load_urdf(robot.urdf_path.with_name('missing.urdf'), IIWA14_EE_FRAME)
