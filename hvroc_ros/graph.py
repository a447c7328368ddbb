"""The session graph as data: which nodes run in which mode, and what each publishes and hears.

One table (:data:`NODES`) serves the runner's process list and run file, the launch file,
``hvroc graph``, the benchmarks and the start-up checks: every subscriber count a node waits for
is derived from it (:func:`wait_counts`), and the live DDS graph is checked against it before the
first step (:func:`foreign_endpoints`), so a second session or another robot on the same domain
stops a session before it records. No rclpy here.
"""

import itertools
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from hvroc_ros import contract
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.driver_profiles import DriverProfile

DISPLAY_MODES = ('headless', 'windowed', 'fullscreen')
PILOT_INPUTS = ('mouse', 'gamepad', 'keyboard')  # hvroc_ros.display.pilot_input.INPUTS
ROBOT_CHAINS = ('sim', 'driver', 'none')


class GraphError(HvrocError, ValueError):
    """Contradictory graph options; the message names them."""


@dataclass(frozen=True)
class Mode:
    """What a session starts.

    Attributes
    ----------
    sim_human : bool
        The simulated participant answers each state (else a person's force comes from outside).
    robot : str
        ``sim``: the simulated iiwa and the admittance bridge carry the simulated participant's
        force; ``driver``: the bridge faces a robot driver (a person at the robot, or the
        driver emulator); ``none``: the force reaches the mass directly.
    display : str or None
        Display mode, or None for no display.
    driver : DriverProfile or None
        The driver's topics (``robot`` ``driver`` only; None where a node rebuilds the mode
        from the node names, :func:`mode_from_nodes`: then the driver's topics are unknown and
        left out of the edges).
    emulate : bool
        The driver emulator stands in for the driver, and the simulated participant pushes on
        its flange.
    pilot_input : str or None
        A pilot session: a person drives the mass with this device through the display's
        window (no robot, no simulated participant), and the display publishes the force.
    """

    sim_human: bool = True
    robot: str = 'sim'
    display: str | None = None
    driver: DriverProfile | None = None
    emulate: bool = False
    pilot_input: str | None = None

    def __post_init__(self) -> None:
        if self.robot not in ROBOT_CHAINS:
            raise GraphError(f'robot chain: expected one of {ROBOT_CHAINS}, got {self.robot!r}')
        if self.display not in (None, *DISPLAY_MODES):
            raise GraphError(f'display: expected one of {DISPLAY_MODES}, got {self.display!r}')
        if self.robot == 'sim' and not self.sim_human:
            raise GraphError('the simulated robot needs the simulated participant (--sim-human)')
        if self.driver is not None and self.robot != 'driver':
            raise GraphError('a driver profile belongs to the robot driver chain only')
        if self.emulate and self.robot != 'driver':
            raise GraphError('--emulate-driver needs --robot-driver PROFILE')
        if self.emulate and not self.sim_human:
            raise GraphError(
                '--emulate-driver needs --sim-human (someone must push on the emulated flange)'
            )
        if self.robot == 'driver' and self.sim_human and not self.emulate:
            raise GraphError(
                'a robot driver is driven by a person: drop --sim-human or --robot-driver, '
                'or add --emulate-driver'
            )
        if self.pilot_input is not None:
            self._check_pilot()

    def _check_pilot(self) -> None:
        if self.pilot_input not in PILOT_INPUTS:
            raise GraphError(f'input: expected one of {PILOT_INPUTS}, got {self.pilot_input!r}')
        if self.sim_human:
            raise GraphError('--input is a person at the screen: drop --sim-human or --input')
        if self.robot != 'none':
            raise GraphError('--input pilots without a robot: drop --robot-driver or --input')
        if self.display not in ('windowed', 'fullscreen'):
            raise GraphError(
                '--input reads the display window: use --display windowed or fullscreen'
            )


def default_display(display: str | None, pilot_input: str | None) -> str | None:
    """Return the display mode to start: ``display``, or a window for a pilot without one."""
    return display or ('windowed' if pilot_input else None)


def mode_from_options(
    *, sim_human: bool, no_robot: bool = False, robot_driver: DriverProfile | None = None,
    emulate_driver: bool = False, display: str | None = None, pilot_input: str | None = None,
) -> Mode:
    """Return the mode the command-line options describe (``hvroc session|study|graph``)."""
    if no_robot and robot_driver:
        raise GraphError('--no-robot contradicts --robot-driver')
    if emulate_driver and robot_driver is None:
        raise GraphError('--emulate-driver needs --robot-driver PROFILE')
    if robot_driver:
        return Mode(
            sim_human=sim_human, robot='driver', display=display, driver=robot_driver,
            emulate=emulate_driver, pilot_input=pilot_input,
        )
    robot = 'sim' if sim_human and not no_robot else 'none'
    return Mode(sim_human=sim_human, robot=robot, display=display, pilot_input=pilot_input)


@dataclass(frozen=True)
class NodeSpec:
    """One node of the table.

    Attributes
    ----------
    name : str
        Node name (also the run file's ``/**/<name>`` block and the log file's name).
    executable : str
        Console script (``ros2 run hvroc_ros <executable>``).
    module : str
        Python module with ``main()``, for ``python -m``.
    runs_in : callable
        Whether the node runs in a mode.
    publishes, subscribes : callable
        The contract topics it publishes / subscribes in a mode.
    node_class : str
        The node's class in ``module`` (the in-process transport builds it directly).
    waited_for : callable
        Whether other nodes wait for its subscriptions before they start in a mode (the display
        only with a person at the screen, who starts the block from its instructions and, as a
        pilot, whose force it carries: elsewhere a late display only misses frames, never data).
    stop_rank : int
        Stop order after the sim: lower first (the recorder last, after the drain); nodes of
        one rank are stopped together.
    """

    name: str
    executable: str
    module: str
    runs_in: Callable[[Mode], bool]
    publishes: Callable[[Mode], tuple[contract.Topic, ...]]
    subscribes: Callable[[Mode], tuple[contract.Topic, ...]]
    node_class: str
    waited_for: Callable[[Mode], bool] = lambda mode: True
    stop_rank: int = 0


def _always(mode: Mode) -> bool:
    return True


def _human_force(mode: Mode) -> contract.Topic:
    """Return where the simulated participant pushes: the (emulated) arm, else the mass."""
    arm = mode.robot == 'sim' or mode.emulate
    return contract.APPLIED_WRENCH if arm else contract.HUMAN_WRENCH


def _driver_outputs(mode: Mode) -> tuple[contract.Topic, ...]:
    """Return what the arm publishes: iiwa_sim's joint states, or a driver's two topics."""
    if mode.robot != 'driver':
        return (contract.JOINT_STATES,)
    return () if mode.driver is None else (mode.driver.joint_states, mode.driver.force_input)


def _commands(mode: Mode) -> tuple[contract.Topic, ...]:
    if mode.robot != 'driver':
        return (contract.JOINT_COMMANDS,)
    return () if mode.driver is None else (mode.driver.commands,)


def _recorded(mode: Mode) -> tuple[contract.Topic, ...]:
    robot = contract.ROBOT_TOPICS if mode.robot == 'sim' else ()
    if mode.robot == 'driver':
        applied = (contract.APPLIED_WRENCH,) if mode.emulate else ()
        robot = (*_driver_outputs(mode), *_commands(mode), *applied)
    display = (contract.DISPLAY_FLIP,) if mode.display else ()
    return (*contract.SESSION_TOPICS, *display, *robot)


SIM = 'mass_damper_sim'
RECORDER = 'recorder'
EMULATOR = 'driver_emulator'

# Start order is the table's order: the recorder first (it subscribes to everything), the sim
# last (it takes the first step once everything it waits for has matched). The force's topic
# comes first in a node's publishes; the sim, the answerers and the recorder also publish
# ``invalid`` events.
NODES = (
    NodeSpec(
        RECORDER, 'recorder', 'hvroc_ros.recording.node', _always,
        publishes=lambda m: (contract.PROGRESS, contract.EVENTS), subscribes=_recorded,
        node_class='Recorder', stop_rank=9,
    ),
    NodeSpec(
        'task_scheduler', 'task_scheduler', 'hvroc_ros.task.node', _always,
        publishes=lambda m: (contract.TARGET, contract.EVENTS, contract.PROGRESS),
        subscribes=lambda m: (contract.STATE, contract.EVENTS),
        node_class='TaskScheduler', stop_rank=1,
    ),
    NodeSpec(
        'hvroc_automation', 'hvroc_automation', 'hvroc_ros.automation.node', _always,
        publishes=lambda m: (contract.AUTOMATION_WRENCH, contract.EVENTS),
        subscribes=lambda m: (contract.STATE, contract.EVENTS),
        node_class='HvrocAutomation', stop_rank=1,
    ),
    NodeSpec(
        'sim_human', 'sim_human', 'hvroc_ros.human.node', lambda m: m.sim_human,
        publishes=lambda m: (_human_force(m), contract.EVENTS),
        subscribes=lambda m: (contract.STATE, contract.EVENTS),
        node_class='SimHuman', stop_rank=1,
    ),
    NodeSpec(
        'iiwa_sim', 'iiwa_sim', 'hvroc_ros.robot.iiwa_sim_node', lambda m: m.robot == 'sim',
        publishes=lambda m: (contract.JOINT_STATES,),
        subscribes=lambda m: (contract.JOINT_COMMANDS, contract.APPLIED_WRENCH),
        node_class='IiwaSim', stop_rank=5,
    ),
    NodeSpec(
        EMULATOR, 'driver_emulator', 'hvroc_ros.robot.emulator_node', lambda m: m.emulate,
        publishes=_driver_outputs,
        subscribes=lambda m: (*_commands(m), contract.APPLIED_WRENCH),
        node_class='DriverEmulator', stop_rank=5,
    ),
    NodeSpec(
        'iiwa_admittance_bridge', 'iiwa_admittance_bridge',
        'hvroc_ros.robot.bridge_node', lambda m: m.robot != 'none',
        publishes=lambda m: (contract.HUMAN_WRENCH, *_commands(m)),
        subscribes=lambda m: (contract.STATE, *_driver_outputs(m)),
        node_class='IiwaAdmittanceBridge', stop_rank=4,
    ),
    NodeSpec(
        'display', 'hvroc_display', 'hvroc_ros.display.node', lambda m: m.display is not None,
        publishes=lambda m: (
            (contract.HUMAN_WRENCH,) if m.pilot_input else ()
        ) + (contract.DISPLAY_FLIP,),
        subscribes=lambda m: (contract.STATE, contract.EVENTS),
        node_class='DisplayNode', waited_for=lambda m: not m.sim_human, stop_rank=0,
    ),
    NodeSpec(
        SIM, 'mass_damper_sim', 'hvroc_ros.sim.node', _always,
        publishes=lambda m: (contract.STATE, contract.EVENTS),
        subscribes=lambda m: (
            contract.HUMAN_WRENCH, contract.AUTOMATION_WRENCH, contract.EVENTS, contract.PROGRESS
        ),
        node_class='MassDamperSim', stop_rank=-1,
    ),
)


NODE_NAMES = frozenset(node.name for node in NODES)


def nodes(mode: Mode) -> tuple[NodeSpec, ...]:
    """Return the nodes a mode starts, in start order."""
    return tuple(node for node in NODES if node.runs_in(mode))


def node(name: str) -> NodeSpec:
    """Return one node of the table by name."""
    for spec in NODES:
        if spec.name == name:
            return spec
    raise GraphError(f'no node {name!r} in the session graph')


def stop_groups(mode: Mode) -> list[tuple[str, ...]]:
    """Return the node names to stop after the sim, in groups stopped one after the other.

    The nodes of a group are stopped together (each takes a few hundred ms to end, most of it
    the middleware's shutdown): the participant, the automation and the scheduler, which
    only answer the sim and announce the trials, then the robot chain from the bridge to the
    arm, the recorder last.
    """
    ranked = sorted((n for n in nodes(mode) if n.name != SIM), key=lambda n: n.stop_rank)
    return [tuple(n.name for n in group)
            for _, group in itertools.groupby(ranked, key=lambda n: n.stop_rank)]


def stop_order(mode: Mode) -> list[str]:
    """Return the node names to stop after the sim, in order (the recorder last)."""
    return [name for group in stop_groups(mode) for name in group]


def external_topics(mode: Mode) -> tuple[contract.Topic, ...]:
    """Topics on which endpoints outside the graph belong to the session.

    Without the simulated participant a person's force is published by something we do not
    start (a robot driver's bridge run elsewhere, or a test); with a real driver, the driver
    publishes the joint states and takes the commands.
    """
    if mode.robot == 'driver' and not mode.emulate:
        return (*_driver_outputs(mode), *_commands(mode))
    if not mode.sim_human:
        return (contract.HUMAN_WRENCH,)
    return ()


Endpoints = dict[str, tuple[Counter, Counter]]


def endpoints(mode: Mode) -> Endpoints:
    """Return, per topic, the node names that publish and that subscribe it (as multisets)."""
    table: Endpoints = {}
    for spec in nodes(mode):
        for topic in spec.publishes(mode):
            table.setdefault(topic.name, (Counter(), Counter()))[0][spec.name] += 1
        for topic in spec.subscribes(mode):
            table.setdefault(topic.name, (Counter(), Counter()))[1][spec.name] += 1
    return table


def wait_counts(mode: Mode, name: str) -> dict[str, int]:
    """Return, per topic node ``name`` publishes, how many graph nodes it must wait for."""
    spec = node(name)
    counts = {}
    for topic in spec.publishes(mode):
        counts[topic.name] = sum(
            1 for other in nodes(mode)
            if other.waited_for(mode) and other.name != name and topic in other.subscribes(mode)
        )
    return counts


def foreign_endpoints(
    mode: Mode,
    observed: Mapping[str, tuple[Iterable[str], Iterable[str]]],
    *,
    ours: Iterable[str] | None = None,
) -> list[str]:
    """Return one line per endpoint on a contract topic that is not this session's.

    Any foreign publisher counts (it would feed the session's nodes and bag), and so does any
    subscriber named like one of the table's nodes (another session's); a subscriber with
    another name only watches and is let be.

    Parameters
    ----------
    mode : Mode
    observed : mapping of topic name to (publisher node names, subscriber node names)
        What the live graph shows, one name per endpoint.
    ours : iterable of str, optional
        The names of the session's nodes that may already exist; default: all of the mode's.
        Before the session starts this is empty: any endpoint on a contract topic is foreign.

    Returns
    -------
    list of str
        Empty when the graph is the session's own.
    """
    expected = endpoints(mode)
    allowed_names = set(n.name for n in nodes(mode)) if ours is None else set(ours)
    external = {topic.name for topic in external_topics(mode)}
    problems = []
    for topic, (publishers, subscribers) in sorted(observed.items()):
        if topic not in contract.TOPICS or topic in external:
            continue
        pubs, subs = expected.get(topic, (Counter(), Counter()))
        for role, names, allowed in (
            ('publishes', publishers, pubs), ('subscribes', subscribers, subs)
        ):
            seen = Counter(names)
            for name, count in sorted(seen.items()):
                if role == 'subscribes' and name not in NODE_NAMES:
                    continue  # an observer (ros2 topic echo, rqt, a monitor) changes no data
                limit = allowed[name] if name in allowed_names else 0
                if count > limit:
                    problems.append(
                        f'{topic}: {count - limit} foreign node {name!r} {role} it'
                        f' (this session has {limit})'
                    )
    return problems


def missing_subscriptions(
    mode: Mode, observed: Mapping[str, tuple[Iterable[str], Iterable[str]]]
) -> list[str]:
    """Return one line per subscription of a waited-for node that the live graph lacks yet.

    A node of the chain creates its subscriptions only once its own outputs have matched, so
    the sim seeing its direct neighbours is not yet the whole chain: the first state would be
    answered only once the last link is discovered, later than a lockstep step waits. Only
    nodes the graph shows at all are checked (that every node is there is what the sim's own
    subscriber counts ask). The publishers need no check: a node creates them first (the
    ``invalid`` events publisher even only when it has something to say).

    Parameters
    ----------
    mode : Mode
    observed : mapping of topic name to (publisher node names, subscriber node names)

    Returns
    -------
    list of str
        Empty when every waited-for node in the graph has all its subscriptions there.
    """
    present = {name for pair in observed.values() for names in pair for name in names}
    waited = {spec.name for spec in nodes(mode) if spec.waited_for(mode) and spec.name in present}
    problems = []
    for topic, (_, expected) in sorted(endpoints(mode).items()):
        seen = Counter(observed.get(topic, ((), ()))[1])
        for name, count in sorted(expected.items()):
            if name in waited and seen[name] < count:
                problems.append(f'{topic}: {name} has not subscribed yet')
    return problems


def problem_summary(problems: list[str], most: int = 3) -> str:
    """Return the first ``most`` problems (endpoints), and how many more there are, as one line."""
    shown = '; '.join(problems[:most])
    rest = len(problems) - most
    return f'{shown}; and {rest} more' if rest > 0 else shown


def describe(mode: Mode) -> dict:
    """Return the graph as data (``hvroc graph --json``).

    ``{"mode": {...}, "nodes": [{"name", "executable", "publishes", "subscribes"}, ...]}``
    """
    return {
        'mode': {
            'sim_human': mode.sim_human, 'robot': mode.robot, 'display': mode.display,
            'pilot_input': mode.pilot_input,
            **({'driver': mode.driver.name, 'emulate': mode.emulate} if mode.driver else {}),
        },
        'nodes': [
            {
                'name': spec.name,
                'executable': spec.executable,
                'publishes': [t.name for t in spec.publishes(mode)],
                'subscribes': [t.name for t in spec.subscribes(mode)],
            }
            for spec in nodes(mode)
        ],
    }


def mode_from_nodes(names: Iterable[str]) -> Mode:
    """Return the mode whose graph has these nodes (a run file names its nodes, not its mode)."""
    names = set(names)
    robot = 'sim' if 'iiwa_sim' in names else 'none'
    robot = 'driver' if robot == 'none' and 'iiwa_admittance_bridge' in names else robot
    return Mode(
        sim_human='sim_human' in names,
        robot=robot,
        display='headless' if 'display' in names else None,
        emulate=EMULATOR in names,
    )
