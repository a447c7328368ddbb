"""What a session run needs, checked before anything is started."""

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hvroc_ros import contract
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.display.render import gamepad_count, screen_problem
from hvroc_ros.driver_profiles import DriverProfile, DriverProfileError, load_profile
from hvroc_ros.graph import GraphError, Mode, mode_from_options
from hvroc_ros.io.gains_file import load_gains
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject

ROBOT_CONFIG = 'robot.yaml'

DISCOVERY_RANGES = {
    'localhost': 'LOCALHOST',
    'subnet': 'SUBNET',
    'system_default': 'SYSTEM_DEFAULT',
    'off': 'OFF',
}
DISCOVERY_ENV = 'HVROC_DISCOVERY_RANGE'
TRANSPORTS = ('dds', 'inprocess')


class SessionError(HvrocError, RuntimeError):
    """The session could not be run (bad arguments, a node failed, a timeout)."""


@dataclass(frozen=True)
class SessionSpec:
    """Everything a session run needs.

    Attributes
    ----------
    participant : str
        Pseudonym (study code).
    condition : str
        ``human``, ``high`` or ``low``.
    out : Path
        Study data root.
    session : int
        Session number (one condition per session directory).
    order : str, optional
        Condition order recorded in ``session.json`` (default: the condition).
    gains : Path, optional
        Gains file; required for high / low, refused for human.
    subject : Path, optional
        Subject file of the simulated participant and the grid (default: the paper's subject).
    model : Path, optional
        Subject file the automation's gains were synthesised for, e.g. a participant's
        identified model while the simulated participant is the true one (default: ``subject``).
    sim_human : bool
        Start the simulated participant (else an external node publishes the human force).
    trials : int, optional
        Reaches of the alternating sequence (default: config/session.yaml).
    seed : int
    lockstep : bool
    discovery : str, optional
        Key of :data:`DISCOVERY_RANGES`, ``inherit`` (leave the environment alone), or None for
        the default (``$HVROC_DISCOVERY_RANGE``, else localhost for simulated sessions).
    overrides : mapping
        More node parameters, ``{node: {name: value}}`` (``'/**'`` for all nodes).
    timeout_s : float, optional
        Give up after this long (wall clock).
    robot : bool
        With the simulated participant: route its force through the simulated iiwa and the
        admittance bridge; False keeps the direct path (``--no-robot``, for debugging).
    robot_driver : str, optional
        Driver profile (``config/drivers.yaml``): start the bridge (not the simulated iiwa)
        against that driver's topics, a person at the robot or the emulator.
    emulate_driver : bool
        Start the driver emulator in place of the driver (with the simulated participant).
    driver_profiles : Path, optional
        Drivers file instead of the shipped ``config/drivers.yaml``.
    display : str, optional
        Also start the falling-block display in this mode (``headless``, ``windowed``,
        ``fullscreen``).
    transport : str
        ``dds``: one process per node over DDS; ``inprocess``: the same nodes in one process,
        messages handed over in memory (lockstep only; :mod:`hvroc_ros.ros.inprocess`).
    pilot_input : str, optional
        A pilot session: a person drives the mass with ``mouse``, ``gamepad`` or ``keyboard``
        through the display window, realtime, no robot (:mod:`hvroc_ros.display.pilot_input`).
        Marked as pilot in ``session.json``, the bag's metadata and the summary line.
    params_file : Path, optional
        A lab's ROS 2 parameter file (``--params-file``), laid over the shipped defaults and the
        person profile, under what the session sets itself (:mod:`hvroc_ros.run.run_file`);
        recorded in ``session.json``.
    """

    participant: str
    condition: str
    out: Path
    session: int = 1
    order: str | None = None
    gains: Path | None = None
    subject: Path | None = None
    model: Path | None = None
    sim_human: bool = True
    trials: int | None = None
    seed: int = 0
    lockstep: bool = True
    discovery: str | None = None
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    timeout_s: float | None = None
    robot: bool = True
    robot_driver: str | None = None
    emulate_driver: bool = False
    driver_profiles: Path | None = None
    display: str | None = None
    transport: str = 'dds'
    pilot_input: str | None = None
    params_file: Path | None = None

    @property
    def driver(self) -> DriverProfile | None:
        """The driver profile (raises DriverProfileError for an unknown or malformed one)."""
        if self.robot_driver is None:
            return None
        return load_profile(self.robot_driver, self.driver_profiles)

    @property
    def mode(self) -> Mode:
        """The graph this spec starts (raises GraphError for contradictory options)."""
        return mode_from_options(
            sim_human=self.sim_human,
            no_robot=not self.robot,
            robot_driver=self.driver,
            emulate_driver=self.emulate_driver,
            display=self.display,
            pilot_input=self.pilot_input,
        )

    @property
    def pilot(self) -> bool:
        """A pilot session (a person at the screen, no robot): never the study's real data."""
        return self.pilot_input is not None

    @property
    def on_this_machine(self) -> bool:
        """Every node runs here (simulated participant or pilot): loopback DDS, a free domain."""
        return self.sim_human or self.pilot


def subject_path(spec: SessionSpec) -> Path:
    """Return the simulated participant's subject file (``spec.subject``, else the paper's)."""
    return (spec.subject or config_file(contract.DEFAULT_SUBJECT_FILE)).resolve()


def model_path(spec: SessionSpec) -> Path:
    """Return the subject file the automation loads (``spec.model``, else the subject)."""
    return spec.model.resolve() if spec.model else subject_path(spec)


def check_driver(profile: DriverProfile) -> None:
    """Check a driver profile against the robot model of ``config/robot.yaml``.

    Raises
    ------
    SessionError
        A wrench frame the model does not have, or not one joint name per model joint.
    """
    from hvroc_ros.robot.model import load_robot  # Pinocchio: only for driver sessions

    shipped = node_defaults('', str(config_file(ROBOT_CONFIG)))
    robot = load_robot(shipped['robot'], shipped['urdf_file'])
    if profile.wrench_frame and not robot.model.existFrame(profile.wrench_frame):
        raise SessionError(
            f'driver profile {profile.name!r}: wrench_frame {profile.wrench_frame!r} is not a '
            f'frame of the {robot.name} model'
        )
    if len(profile.joint_names) != robot.nq:
        raise SessionError(
            f'driver profile {profile.name!r}: {len(profile.joint_names)} joint_names for the '
            f'{robot.nq} joints of the {robot.name} model'
        )


@dataclass(frozen=True)
class SessionInputs:
    """A session's subject and model, each read and checked once (:func:`check_spec`).

    The runner and the launch plan hand them to the run file, which passes the models on to
    the nodes, so no node reads the subject file again. The gains are checked against the
    model here; the automation loads them itself (an .npz file is no parameter).
    """

    subject_path: Path
    subject: SubjectParameters
    model_path: Path
    model: SubjectParameters


def load_inputs(spec: SessionSpec) -> SessionInputs:
    """Read the subject and the automation's model (the same file once); check the gains."""
    path, model_file = subject_path(spec), model_path(spec)
    subject = load_subject(path).subject
    model = subject if model_file == path else load_subject(model_file).subject
    if (model.dt, model.horizon) != (subject.dt, subject.horizon):
        raise SessionError(
            f'the automation model runs at dt {model.dt} s, N {model.horizon} but the session '
            f'at dt {subject.dt} s, N {subject.horizon}'
        )
    if spec.gains is not None:
        gains = load_gains(spec.gains, model)  # GainsFileError names the mismatch
        variability = gains.metadata.get('variability')
        if variability is not None and variability != spec.condition:
            raise SessionError(
                f'{spec.gains}: made for variability {variability!r}, not {spec.condition!r}'
            )
    return SessionInputs(path, subject, model_file, model)


def check_spec(spec: SessionSpec) -> SessionInputs:
    """Validate a spec before anything is started; return its inputs, read once.

    Raises
    ------
    SessionError
        Unknown condition, missing or superfluous gains, a gains file made for another subject,
        lockstep without the simulated participant, contradictory graph options, the
        in-process transport with realtime, a display or a robot driver, a window without a
        screen, a gamepad pilot without a gamepad.
    ParamsFileError
        A bad params file, or one that sets what the session sets itself.
    """
    if spec.condition not in contract.CONDITIONS:
        raise SessionError(
            f'condition: expected one of {contract.CONDITIONS}, got {spec.condition!r}'
        )
    if spec.condition == 'human' and spec.gains is not None:
        raise SessionError('condition human runs without automation: drop --gains')
    if spec.condition != 'human' and spec.gains is None:
        raise SessionError(f'condition {spec.condition} needs --gains FILE')
    if spec.lockstep and not spec.sim_human:
        raise SessionError('--lockstep needs --sim-human (a person cannot wait for the sim)')
    try:
        mode = spec.mode
    except (GraphError, DriverProfileError) as error:
        raise SessionError(str(error)) from None
    if mode.driver is not None:
        check_driver(mode.driver)
        if mode.emulate and spec.lockstep:
            raise SessionError(
                '--emulate-driver runs on its own clock, as a driver does: add --realtime'
            )
    if spec.transport not in TRANSPORTS:
        raise SessionError(
            f'transport: expected one of {list(TRANSPORTS)}, got {spec.transport!r}'
        )
    if spec.transport == 'inprocess' and not spec.lockstep:
        raise SessionError('--transport inprocess runs lockstep only: drop --realtime')
    if spec.transport == 'inprocess' and (spec.display or spec.robot_driver):
        raise SessionError(
            '--transport inprocess runs no display and no robot driver (they need DDS)'
        )
    if spec.pilot_input == 'gamepad' and gamepad_count() == 0:
        raise SessionError('--input gamepad: no gamepad connected')
    if spec.display in ('windowed', 'fullscreen') and (problem := screen_problem()):
        raise SessionError(f'--display {spec.display}: {problem}')
    if spec.discovery not in (None, 'inherit', *DISCOVERY_RANGES):
        raise SessionError(f'discovery: expected one of {sorted(DISCOVERY_RANGES)} or inherit')
    inputs = load_inputs(spec)
    if spec.params_file is not None:
        from hvroc_ros.run.run_file import run_parameters  # run_file imports this module

        run_parameters(spec, inputs, Path('bag'), Path('report.json'))
    return inputs
