"""Robot models: a URDF loaded by Pinocchio into a frozen `RobotModel`, and flange kinematics.

Also the set-up both robot nodes share: which arm (`load_robot`), its base frame, and a start
pose that is not singular (`start_configuration`). Everything downstream (`wrench`,
`tracking`, `arm_sim`, `bridge`) takes a `RobotModel` and a Pinocchio ``Data`` workspace, so
the same code runs on the shipped KUKA LBR iiwa 14 R820 and on any fixed-base arm of
example-robot-data (`load_example_robot_arm`).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from hvroc_ros.core._validate import as_array
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.io.paths import ament_share_directory, shipped_file

IIWA14_URDF = 'iiwa14.urdf'
IIWA14_EE_FRAME = 'lbr_link_ee'

# Start pose of the iiwa for the study [deg], joints A1..A7. q = 0 is fully singular (A1, A3, A5,
# A7 collinear), so no wrench can be estimated there.
# A2 = 45 and A4 = -90 put a right angle at the elbow, 30 deg inside the A4 limit; A6 = 180 - A2 +
# A4 = 45 points the flange straight down; A3 = A5 = A7 = 0 keep the arm in the x-z plane. The
# task axis runs along world y through the flange, so moving across the front is mostly an A1
# rotation and the elbow stays bent: the Jacobian stays well conditioned over the whole axis
# (test/robot/test_tracking.py). Of the bent
# poses scanned (A2 10..60, A4 -120..-35, flange down) this is the best condition that keeps a
# 30 deg margin to the limits.
IIWA14_START_POSE_DEG = (0.0, 45.0, 0.0, -90.0, 0.0, 45.0, 0.0)

# Fixed-base arms of example-robot-data known to the loader: URDF path inside the package share
# directory, flange frame, joints to lock (grippers) and a start pose [rad] of the arm joints (the
# SRDF "default" pose for the panda). Read-only on purpose.
EXAMPLE_ROBOT_ARMS = MappingProxyType(
    {
        'panda': MappingProxyType(
            {
                'urdf': 'robots/panda_description/urdf/panda.urdf',
                'ee_frame': 'panda_link8',
                'locked_joints': ('panda_finger_joint1', 'panda_finger_joint2'),
                'q_start': (0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398),
            }
        ),
    }
)


IIWA14 = 'iiwa14'
ROBOT_CHOICES = (IIWA14, *EXAMPLE_ROBOT_ARMS)

# Smallest singular value of the flange Jacobian J (6, nv) at or below which a pose counts as
# singular: no wrench is estimated there and no session starts there. J mixes units (m/rad in
# the linear rows, 1 in the angular ones), so the value only suits arms of the iiwa's size: q = 0
# has 0, the bent pose (0, 30, 0, -60, 0, 90, 0) 0.16 and the start pose 0.23
# (test/robot/test_urdf.py); libfranka reportedly zeroes its estimate at about 0.08
# (frankarobotics/libfranka issue #76).
DEFAULT_SIGMA_MIN = 0.05


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A fixed-base arm: Pinocchio model, flange frame and joint limits.

    Attributes
    ----------
    name : str
        Robot name (from the URDF).
    model : pinocchio.Model
        Kinematic and inertial model. Shared: treat it as read-only.
    ee_frame : str
        Name of the end-effector (flange) frame.
    ee_frame_id : int
        Pinocchio frame index of ``ee_frame``.
    joint_names : tuple of str
        Names of the actuated joints, in configuration order.
    q_min, q_max : (nq,) ndarray
        Joint position limits [rad, or m for prismatic joints].
    v_max : (nv,) ndarray
        Joint velocity limits [rad/s], all > 0.
    effort_max : (nv,) ndarray
        Joint effort limits [Nm].
    q_start : (nq,) ndarray
        Well-conditioned start configuration of the study, inside the position limits.
    urdf_path : pathlib.Path or None
        The URDF file the model was read from.

    Notes
    -----
    The arrays are read-only. One ``pinocchio.Data`` per user (thread, node, test) comes from
    `create_data`; the functions of this package write into the ``Data`` they are given.
    """

    name: str
    model: pin.Model = field(repr=False)
    ee_frame: str
    ee_frame_id: int
    joint_names: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    effort_max: np.ndarray
    q_start: np.ndarray
    urdf_path: Path | None = None

    @property
    def nq(self) -> int:
        """Size of a configuration vector q."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Size of a joint velocity or joint torque vector."""
        return self.model.nv

    def create_data(self) -> pin.Data:
        """Return a new Pinocchio ``Data`` workspace for this model."""
        return self.model.createData()

    def check_configuration(self, q: object, name: str = 'q') -> np.ndarray:
        """Return ``q`` as a finite float array of shape (nq,).

        Raises
        ------
        DimensionError
            If the shape is not (nq,).
        ParameterError
            If an entry is NaN or infinite.
        """
        return as_array(q, (self.nq,), name)


def read_only(values: object) -> np.ndarray:
    """Return ``values`` as a float array that cannot be written (shared, frozen models)."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


def find_urdf(filename: str = IIWA14_URDF) -> Path:
    """Return the path of a URDF shipped in ``urdf/`` (source tree first, then the ament share).

    Raises
    ------
    FileNotFoundError
        If no candidate exists; the message lists the places searched.
    """
    return shipped_file('urdf', filename)


def load_urdf(
    path: str | Path,
    ee_frame: str,
    *,
    locked_joints: tuple[str, ...] = (),
    q_start: object = None,
) -> RobotModel:
    """Load a fixed-base arm from a URDF file (meshes are not loaded).

    ``locked_joints`` (e.g. gripper fingers) are removed, fixed at their neutral value;
    ``q_start`` [rad] defaults to the neutral configuration of the reduced model.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ParameterError
        If a frame or joint name is unknown, a velocity limit is not > 0 (the simulated arm
        divides by it), or ``q_start`` is outside the position limits.
    DimensionError
        If ``q_start`` has the wrong length.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'URDF file not found: {path}')
    model = pin.buildModelFromUrdf(str(path))
    if locked_joints:
        unknown = [j for j in locked_joints if not model.existJointName(j)]
        if unknown:
            raise ParameterError(f'locked_joints: unknown joints {unknown} in {path.name}')
        ids = [model.getJointId(j) for j in locked_joints]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    if not model.existFrame(ee_frame):
        raise ParameterError(f'ee_frame: no frame {ee_frame!r} in {path.name}')
    joint_names = tuple(model.names[1:])
    v_max = read_only(model.velocityLimit)
    bad = [n for n, v in zip(joint_names, v_max, strict=False) if not (np.isfinite(v) and v > 0)]
    if bad:
        raise ParameterError(f'{path.name}: velocity limit must be > 0 rad/s for joints {bad}')
    q_min = read_only(model.lowerPositionLimit)
    q_max = read_only(model.upperPositionLimit)
    q0 = pin.neutral(model) if q_start is None else as_array(q_start, (model.nq,), 'q_start')
    if np.any(q0 < q_min) or np.any(q0 > q_max):
        raise ParameterError(f'q_start: outside the position limits of {path.name}: {q0}')
    return RobotModel(
        name=model.name,
        model=model,
        ee_frame=ee_frame,
        ee_frame_id=model.getFrameId(ee_frame),
        joint_names=joint_names,
        q_min=q_min,
        q_max=q_max,
        v_max=v_max,
        effort_max=read_only(model.effortLimit),
        q_start=read_only(q0),
        urdf_path=path,
    )


def iiwa14_start_pose() -> np.ndarray:
    """Return `IIWA14_START_POSE_DEG` (A1..A7) in radians, (7,)."""
    return np.radians(IIWA14_START_POSE_DEG)


def load_iiwa14(urdf_path: str | Path | None = None) -> RobotModel:
    """Load the KUKA LBR iiwa 14 R820 (flange ``lbr_link_ee``, ``q_start`` the start pose).

    ``urdf_path`` replaces the shipped ``urdf/iiwa14.urdf`` (same joint and frame names).
    """
    path = find_urdf(IIWA14_URDF) if urdf_path is None else urdf_path
    return load_urdf(path, IIWA14_EE_FRAME, q_start=iiwa14_start_pose())


def example_robot_data_dir() -> Path:
    """Return the share directory of example-robot-data (the one holding ``robots/``).

    The ament index first (a ROS install), then the ``cmeel.prefix`` of the PyPI wheel, which
    ships the URDFs but no Python module.

    Raises
    ------
    FileNotFoundError
        If example-robot-data is not installed.
    """
    candidates = []
    share = ament_share_directory('example-robot-data')
    if share is not None:
        candidates.append(share)
    try:
        distribution = metadata.distribution('example-robot-data')
    except metadata.PackageNotFoundError:
        pass
    else:
        candidates.append(Path(distribution.locate_file('cmeel.prefix/share/example-robot-data')))
    for candidate in candidates:
        if (candidate / 'robots').is_dir():
            return candidate
    raise FileNotFoundError(
        'example-robot-data not found: neither in the ament index nor as a pip wheel '
        f'(searched: {[str(c) for c in candidates]})'
    )


def load_example_robot_arm(name: str = 'panda') -> RobotModel:
    """Load an arm of example-robot-data listed in `EXAMPLE_ROBOT_ARMS` (fingers locked).

    Raises
    ------
    ParameterError
        If ``name`` is not listed.
    FileNotFoundError
        If example-robot-data is not installed.
    """
    if name not in EXAMPLE_ROBOT_ARMS:
        raise ParameterError(f'name: expected one of {sorted(EXAMPLE_ROBOT_ARMS)}, got {name!r}')
    spec = EXAMPLE_ROBOT_ARMS[name]
    return load_urdf(
        example_robot_data_dir() / spec['urdf'],
        spec['ee_frame'],
        locked_joints=spec['locked_joints'],
        q_start=spec['q_start'],
    )


def load_robot(name: str, urdf_file: str = '') -> RobotModel:
    """Load the arm named by the robot nodes' ``robot`` parameter (one of `ROBOT_CHOICES`).

    ``urdf_file`` is for the iiwa only: the example-robot-data arms come with their own.

    Raises
    ------
    ParameterError
        Unknown name, or ``urdf_file`` given for an example-robot-data arm.
    """
    if name == IIWA14:
        return load_iiwa14(urdf_file or None)
    if name not in EXAMPLE_ROBOT_ARMS:
        raise ParameterError(f'robot: expected one of {ROBOT_CHOICES}, got {name!r}')
    if urdf_file:
        raise ParameterError(f'urdf_file: only for {IIWA14}; {name} comes from example-robot-data')
    return load_example_robot_arm(name)


def base_frame(robot: RobotModel) -> str:
    """Return the robot's base frame, the frame of its wrenches: the URDF root link (frame 1)."""
    return robot.model.frames[1].name


def flange_jacobian(robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Return the (6, nv) flange Jacobian in LOCAL_WORLD_ALIGNED, the frame of `wrench`.

    Rows 0-2 give the flange origin's velocity, rows 3-5 its angular velocity, both in world
    axes. ``q`` is not validated (callers validate once); on return ``data.oMf[ee_frame_id]``
    is the flange placement at ``q``.
    """
    return pin.computeFrameJacobian(
        robot.model, data, q, robot.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )


def sigma_min(robot: RobotModel, singular_values: np.ndarray) -> float:
    """Return the smallest singular value of a flange Jacobian from its SVD.

    0 for an arm with fewer than 6 joints: it cannot balance every wrench, so none is estimated.
    """
    return float(singular_values[-1]) if robot.nv >= 6 else 0.0


def flange_sigma_min(robot: RobotModel, data: pin.Data, q: np.ndarray) -> float:
    """Return the smallest singular value of the flange Jacobian at ``q`` (0 if nv < 6)."""
    return sigma_min(robot, np.linalg.svd(flange_jacobian(robot, data, q), compute_uv=False))


def flange_pose(robot: RobotModel, data: pin.Data, q: np.ndarray) -> pin.SE3:
    """Return the flange placement at ``q`` in the base frame, as a view into ``data``.

    For the hot paths: ``q`` is not validated and the result is overwritten by the next call.
    """
    pin.forwardKinematics(robot.model, data, q)
    return pin.updateFramePlacement(robot.model, data, robot.ee_frame_id)


def flange_placement(robot: RobotModel, data: pin.Data, q: object) -> pin.SE3:
    """Return a copy of the flange placement at ``q`` (nq,) [rad] in the base frame.

    Raises
    ------
    DimensionError, ParameterError
        If ``q`` is not a finite (nq,) vector.
    """
    return flange_pose(robot, data, robot.check_configuration(q)).copy()


def start_configuration(
    robot: RobotModel,
    positions: Sequence[float] = (),
    *,
    sigma_min_threshold: float = DEFAULT_SIGMA_MIN,
) -> np.ndarray:
    """Return the start pose of a robot session, (nq,) [rad]: ``positions`` or ``robot.q_start``.

    A pose at or below ``sigma_min_threshold`` is refused: the bridge could estimate no wrench
    there, and the straight iiwa (q = 0) is exactly singular.

    Raises
    ------
    DimensionError
        Wrong number of positions.
    ParameterError
        Not finite, outside the joint limits, or singular.
    """
    q = (
        robot.q_start.copy()
        if len(positions) == 0
        else robot.check_configuration(positions, 'start_positions')
    )
    if np.any(q < robot.q_min) or np.any(q > robot.q_max):
        raise ParameterError(f'start_positions: outside the joint limits of {robot.name}: {q}')
    sigma = flange_sigma_min(robot, robot.create_data(), q)
    if sigma <= sigma_min_threshold:
        raise ParameterError(
            f'start_positions: singular start pose of {robot.name} (smallest singular value of '
            f'the flange Jacobian {sigma:.3g} <= {sigma_min_threshold:.3g}); use a bent pose'
        )
    return q
