"""Robot models: a URDF loaded by Pinocchio into a frozen `RobotModel`, and flange kinematics.

Everything downstream (`wrench`, `tracking`) takes a `RobotModel` and a Pinocchio ``Data``
workspace, so the same code runs on the shipped KUKA LBR iiwa 14 R820 and on any fixed-base arm of
example-robot-data (`load_example_robot_arm`).
"""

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

# Start pose of the iiwa for the study [deg], joints A1..A7 (docs/ros_notes.md 1.5, third row).
# - q = 0 is the straight, fully singular pose (A1, A3, A5, A7 collinear, rank 3): never use it.
# - A2 = 45 and A4 = -90 put a right angle at the elbow: the arm is far from stretched (A4 = 0) and
#   30 deg inside the A4 limit. A6 = 180 - A2 + A4 = 45 points the flange straight down (flange z =
#   -world z), at (0.580, 0, 0.248) m in front of the base. A3 = A5 = A7 = 0 keep the arm in the
#   x-z plane; with A2, A4, A6 bent no two joint axes are collinear.
# - The task axis runs along world y through that point. Moving +-0.2 m across the front is mostly
#   an A1 rotation; the reach grows by only sqrt(0.58^2 + 0.2^2) - 0.58 = 0.034 m, so the elbow
#   stays bent. Measured with `tracking.track_axis` (test/robot/test_tracking.py): singular values
#   of the 6x7 flange Jacobian at s = 0 are 1.84, 1.81, 1.08, 0.40, 0.36, 0.23 (condition 8.0);
#   over s in [-0.2, 0.2] m sigma_min >= 0.216 and the condition number <= 8.6, and every joint
#   stays >= 30 deg inside its limits. That is 4x above `wrench.DEFAULT_SIGMA_MIN` = 0.05.
# - Alternatives scanned (A2 10..60, A4 -120..-35, flange down): A2 30, A4 -60, A6 90
#   (docs/ros_notes.md' session example) reaches condition 12.8 (sigma_min 0.144) at
#   s = +-0.2 m; A4 -115 gives 7.1 but only 5 deg from the A4 limit; A4 = -90 is the best
#   condition with a 30 deg margin.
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


def _read_only(values: object) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


def find_urdf(filename: str = IIWA14_URDF) -> Path:
    """Return the path of a URDF shipped with hvroc_ros.

    Looks first in the source tree (``urdf/`` next to the ``hvroc_ros`` package directory), then in
    the installed ``share/hvroc_ros/urdf`` found through ament_index_python.

    Parameters
    ----------
    filename : str
        File name inside ``urdf/``.

    Returns
    -------
    path : pathlib.Path
        An existing file.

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
    """Load a fixed-base arm from a URDF file.

    Parameters
    ----------
    path : str or pathlib.Path
        URDF file. Meshes are not loaded.
    ee_frame : str
        Name of the end-effector frame (a link or fixed-joint frame of the URDF).
    locked_joints : tuple of str
        Joints removed from the model, fixed at their neutral value (e.g. gripper fingers).
    q_start : (nq,) array_like, optional
        Start configuration of the reduced model [rad]; the neutral configuration if omitted.

    Returns
    -------
    robot : RobotModel

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ParameterError
        If a frame or joint name is unknown, a velocity limit is not > 0, or ``q_start`` is
        outside the position limits.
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
    v_max = _read_only(model.velocityLimit)
    bad = [n for n, v in zip(joint_names, v_max, strict=False) if not (np.isfinite(v) and v > 0)]
    if bad:
        raise ParameterError(f'{path.name}: velocity limit must be > 0 rad/s for joints {bad}')
    q_min = _read_only(model.lowerPositionLimit)
    q_max = _read_only(model.upperPositionLimit)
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
        effort_max=_read_only(model.effortLimit),
        q_start=_read_only(q0),
        urdf_path=path,
    )


def iiwa14_start_pose() -> np.ndarray:
    """Return `IIWA14_START_POSE_DEG` in radians.

    Returns
    -------
    q : (7,) ndarray
        Joint positions A1..A7 [rad].
    """
    return np.radians(IIWA14_START_POSE_DEG)


def load_iiwa14(urdf_path: str | Path | None = None) -> RobotModel:
    """Load the shipped KUKA LBR iiwa 14 R820 (flange frame ``lbr_link_ee``).

    Parameters
    ----------
    urdf_path : str or pathlib.Path, optional
        URDF to load instead of the shipped ``urdf/iiwa14.urdf`` (found by `find_urdf`).

    Returns
    -------
    robot : RobotModel
        With ``q_start`` = `iiwa14_start_pose`.
    """
    path = find_urdf(IIWA14_URDF) if urdf_path is None else urdf_path
    return load_urdf(path, IIWA14_EE_FRAME, q_start=iiwa14_start_pose())


def example_robot_data_dir() -> Path:
    """Return the share directory of example-robot-data.

    Looks in the ament index first (a ROS install), then in the ``cmeel.prefix`` of the
    ``example-robot-data`` wheel from PyPI (which ships the URDFs but no Python module).

    Returns
    -------
    path : pathlib.Path
        A directory holding ``robots/``.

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
    """Load an arm of example-robot-data listed in `EXAMPLE_ROBOT_ARMS`.

    Parameters
    ----------
    name : str
        Key of `EXAMPLE_ROBOT_ARMS`, e.g. ``'panda'`` (fingers locked, flange ``panda_link8``).

    Returns
    -------
    robot : RobotModel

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


def flange_jacobian(robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Compute the flange Jacobian in the LOCAL_WORLD_ALIGNED frame and the flange placement.

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
        Workspace of ``robot.model``; on return ``data.oMf[robot.ee_frame_id]`` is the flange
        placement at ``q``.
    q : (nq,) ndarray
        Joint positions [rad]; not validated here (callers validate once).

    Returns
    -------
    J : (6, nv) ndarray
        Rows 0-2 map joint velocities to the flange origin velocity [m/s] in world axes, rows 3-5
        to the flange angular velocity [rad/s] in world axes.
    """
    return pin.computeFrameJacobian(
        robot.model, data, q, robot.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )


def flange_placement(robot: RobotModel, data: pin.Data, q: np.ndarray) -> pin.SE3:
    """Return the flange placement in the world (base) frame at ``q``.

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
        Workspace of ``robot.model``.
    q : (nq,) array_like
        Joint positions [rad].

    Returns
    -------
    oMf : pinocchio.SE3
        A copy: translation [m] and rotation of the flange frame in the world frame.
    """
    q = robot.check_configuration(q)
    pin.forwardKinematics(robot.model, data, q)
    return pin.updateFramePlacement(robot.model, data, robot.ee_frame_id).copy()
