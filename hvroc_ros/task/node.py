"""task_scheduler: the falling-block task (targets at -0.12 / 0 / +0.12 m).

Follows the sim's steps on ``/hvroc/state`` (step 0 is the first state it sees) and publishes,
from :class:`hvroc_ros.task.schedule.TaskSchedule`, one JSON event per message on
``/hvroc/task/events``: ``announce`` ``announce_lead`` ahead of each trial (with its ``due`` time,
so a display can let the block fall), ``start`` and ``end`` at the trial's first and last sample,
and ``finished`` (the session's last step). The active target goes to ``/hvroc/task/target`` on
every change. Every ``progress_every`` states it reports its progress to a lockstep sim on
``/hvroc/session/progress``. Fields and time base: :mod:`hvroc_ros.trial.events`.

The sequence is set by ``sequence_mode``: ``alternate`` (-0.12 <-> +0.12, ``trials`` reaches,
the simulation default), ``paper`` (75 reaches, 17 of them -0.12 -> +0.12) or ``explicit`` (the
world targets in ``sequence``). Reaches from ``analysed_start`` to ``analysed_target`` are
marked analysed.

Top-up trials. The node hears the ``invalid`` events of every node. When the last trial has
ended and analysed reaches were marked invalid, it appends analysed reaches (each with its way
back, so the alternation holds), at most ``top_up_fraction`` of the planned analysed count,
before it announces ``finished``; the ``finished`` event carries the plan (``planned``,
``planned_analysed``, ``top_up``) and ``min_valid_analysed``, the fewest valid analysed reaches
that leave the block usable (``min_valid_fraction`` of the planned). An invalid mark that
arrives after the finish was announced is counted by the run's summary but topped up no more.
"""

import math

from geometry_msgs.msg import PointStamped
from rclpy.executors import Executor
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros.contract import CONDITIONS, EventError, decode_event, encode_event
from hvroc_ros.ros.bus import NodeBase
from hvroc_ros.ros.messages import (
    EVENTS_QOS,
    EVENTS_TOPIC,
    LATCHED_QOS,
    PROGRESS_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    TARGET_TOPIC,
    event_message,
    progress_message,
    read_state,
    target_message,
)
from hvroc_ros.ros.params import GRAPH_NODES, Param, declare_parameters, log_parameters
from hvroc_ros.ros.spin import refuse_foreign, run_node, wait_for_subscribers
from hvroc_ros.task.schedule import (
    SEQUENCE_MODES,
    EventCursor,
    ScheduleConfig,
    TaskSchedule,
    alternating_targets,
    paper_targets,
)

NODE_NAME = 'task_scheduler'
PARAMETERS = (
    Param('dt', 'Sample time of the plant [s]', 1e-4, 0.1),
    Param('condition', 'Session condition written into every event', choices=CONDITIONS),
    Param('initial_position', 'Where the first trial starts [m]', -1.0, 1.0),
    Param(
        'sequence_mode',
        'Trial sequence: alternate, paper or explicit (the list sequence)',
        choices=SEQUENCE_MODES,
    ),
    Param('sequence', 'World target of each trial in sequence_mode explicit [m]', item_type=float),
    Param('trials', 'Number of reaches in sequence_mode alternate [-]', 1, 100000),
    Param('paper_seed', 'Seed of the fixed order of sequence_mode paper [-]', 0, 2**31 - 1),
    Param('trial_samples', "Samples per trial N (the subject model's horizon) [-]", 2, 100000),
    Param('start_delay', 'Time from the first state to the first trial start [s]', 0.0, 600.0),
    Param('hold_time', "Time from a trial's last sample to the next start [s]", 0.0, 600.0),
    Param('announce_lead', 'Time a trial is announced before its start [s]', 1e-3, 600.0),
    Param('analysed_start', 'Start of the analysed reaches [m]', -1.0, 1.0),
    Param('analysed_target', 'Target of the analysed reaches [m]', -1.0, 1.0),
    Param(
        'progress_every', 'Report progress to a lockstep sim every this many states [-]', 1, 100000
    ),
    Param(
        'min_subscribers',
        'Subscribers of the events needed before following the state [-]',
        0,
        100,
    ),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
    Param(
        'top_up_fraction',
        'Top-up trials: at most this fraction of the planned analysed reaches is appended for '
        'invalid ones [-]',
        0.0,
        1.0,
    ),
    Param(
        'min_valid_fraction',
        'A block needs at least this fraction of its planned analysed reaches valid [-]',
        0.0,
        1.0,
    ),
    GRAPH_NODES,
)


def build_schedule(params: dict) -> TaskSchedule:
    """Return the task schedule the node's parameters describe."""
    if params['sequence_mode'] == 'explicit':
        targets = params['sequence']
    elif params['sequence_mode'] == 'paper':
        targets = paper_targets(params['paper_seed'])
    else:
        targets = alternating_targets(
            params['trials'], params['analysed_start'], params['analysed_target']
        )
    return TaskSchedule(
        ScheduleConfig(
            targets=tuple(targets),
            initial_position=params['initial_position'],
            samples=params['trial_samples'],
            dt=params['dt'],
            start_delay=params['start_delay'],
            hold=params['hold_time'],
            announce_lead=params['announce_lead'],
            condition=params['condition'],
            analysed=(params['analysed_start'], params['analysed_target']),
        )
    )


class TaskScheduler(NodeBase):
    """The task scheduler node."""

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = declare_parameters(self, PARAMETERS)
        log_parameters(self, PARAMETERS, self.params)
        self.schedule = build_schedule(self.params)
        trials = self.schedule.trials()
        self.get_logger().info(
            f'{len(trials)} trials ({self.schedule.n_analysed} analysed), '
            f'{self.schedule.finished_step} steps = '
            f'{self.schedule.finished_step * self.params["dt"]:.1f} s'
        )
        self.cursor: EventCursor | None = None
        self.finished = False
        self.invalid: set[int] = set()  # trials some node marked invalid
        planned = self.schedule.planned_analysed
        self.top_up_cap = math.ceil(self.params['top_up_fraction'] * planned - 1e-9)
        self.min_valid_analysed = math.ceil(self.params['min_valid_fraction'] * planned - 1e-9)
        self.events_pub = self.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)
        self.target_pub = self.create_publisher(PointStamped, TARGET_TOPIC, LATCHED_QOS)
        self.progress_pub = self.create_publisher(Header, PROGRESS_TOPIC, STREAM_QOS)
        self._seen = 0
        self.state_sub = None

    def connect(self, executor: Executor) -> bool:
        """Follow the state once the events have their subscribers (the start-up order)."""
        problem = wait_for_subscribers(
            executor,
            [(self.events_pub, self.params['min_subscribers'], EVENTS_TOPIC)],
            self.params['startup_timeout'],
        )
        if problem:
            self.get_logger().error(f'{problem}; starting anyway')
        refuse_foreign(self, executor, self.params['graph_nodes'])
        self.events_sub = self.create_subscription(
            String, EVENTS_TOPIC, self._on_event, EVENTS_QOS
        )
        self.state_sub = self.create_subscription(
            JointState, STATE_TOPIC, self._on_state, STREAM_QOS
        )
        return problem is None

    def _on_event(self, msg: String) -> None:
        try:
            event = decode_event(msg.data)
        except EventError:
            return  # the nodes that act on events say so; here only invalid trials count
        if event['phase'] == 'invalid':
            self.invalid.add(int(event['trial']))

    def _top_up(self, schedule: TaskSchedule) -> None:
        """Append analysed reaches for the invalid ones, up to the cap, before the finish."""
        valid = sum(t.analysed and t.index not in self.invalid for t in schedule.trials())
        added = schedule.n_analysed - schedule.planned_analysed
        count = min(schedule.planned_analysed - valid, self.top_up_cap - added)
        if count > 0:
            trials = schedule.add_analysed_reaches(count)
            self.get_logger().info(
                f'{valid}/{schedule.planned_analysed} analysed reaches valid: {trials} top-up '
                f'trial{"s" if trials != 1 else ""} appended'
            )

    def _on_state(self, msg: JointState) -> None:
        try:
            stamp_ns, p, _, _ = read_state(msg)
        except ValueError as error:
            self.get_logger().error(f'state ignored: {error}')
            return
        if self.cursor is None:
            self.cursor = EventCursor(self.schedule, stamp_ns, self._top_up)
            self.target_pub.publish(target_message(stamp_ns, self.params['initial_position']))
        for phase, fields in self.cursor.due(self.cursor.step_of(stamp_ns)):
            if phase in ('start', 'end'):
                fields = {**fields, 'position': p, 'stamp': stamp_ns / 1e9}
            elif phase == 'finished':
                fields = {**fields, 'min_valid_analysed': self.min_valid_analysed}
            self.events_pub.publish(event_message(encode_event(phase, fields)))
            if phase == 'start':
                self.target_pub.publish(target_message(stamp_ns, fields['target']))
                self.get_logger().info(
                    f'trial {fields["trial"]}: {fields["start"]:+.3f} -> {fields["target"]:+.3f} m'
                )
            elif phase == 'finished':
                self.finished = True
                self.get_logger().info(f'session ends at step {fields["step"]}')
        self._seen += 1
        if self._seen % self.params['progress_every'] == 0:
            self.progress_pub.publish(progress_message(stamp_ns, NODE_NAME))


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros task_scheduler``)."""
    run_node(TaskScheduler, args)


if __name__ == '__main__':
    main()
