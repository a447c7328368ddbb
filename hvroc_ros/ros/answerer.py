"""What sim_human and hvroc_automation share: they answer each state with a force.

Each has one WrenchStamped output, follows the trial announcements on ``/hvroc/task/events`` into
its ``agent.clock`` (a :class:`hvroc_ros.trial.events.TrialClock`) and answers every
``/hvroc/state``; only how the force is computed differs (``agent.on_state``). A state that is not
finite is never computed from: the agent abandons the trial and the answer is 0 N.
"""

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.executors import Executor
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hvroc_ros.contract import DEFAULT_SUBJECT_FILE
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject, subject_from_text
from hvroc_ros.ros.bus import NodeBase
from hvroc_ros.ros.messages import (
    EVENTS_QOS,
    EVENTS_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    InvalidTrialReporter,
    read_state,
    wrench_message,
)
from hvroc_ros.ros.params import Param, declare_parameters, log_parameters
from hvroc_ros.ros.spin import connect_when_matched
from hvroc_ros.trial.guards import all_finite
from hvroc_ros.trial.quality import NON_FINITE_STATE

SUBJECT_MODEL = Param(
    'subject_model', 'The subject model as YAML, set by the run file (empty: read subject_file)'
)


class StateAnswerer(NodeBase):
    """Base of the answering nodes.

    A subclass passes its parameter specs (with ``subject_file``, ``min_subscribers`` and
    ``startup_timeout``), sets
    ``self.agent`` (with a ``clock``, ``on_state(stamp, *measured)``, ``abandon(stamp)``,
    ``issues``, ``warnings`` and ``spoiled``) and calls :meth:`open_ports`. An issue is logged
    as an error; a spoiled trial is logged as a warning and marked invalid.

    Attributes
    ----------
    measured : int
        How many of (p, v, f) the agent takes.
    on_invalid : str
        What a non-finite state makes the node do, for the log.
    """

    measured = 3
    agent: Any  # the subclass's pure logic: the participant model or the automation
    on_invalid = 'output 0 N'

    def __init__(self, node_name: str, parameters: Sequence[Param], **node_kwargs: object) -> None:
        super().__init__(node_name, **node_kwargs)
        self.params = declare_parameters(self, parameters)
        log_parameters(self, parameters, self.params)
        self.errors = 0
        self.state_sub = None
        self._valid_state = True

    def load_subject(self) -> tuple[str, SubjectParameters]:
        """Return the path and the model of the subject.

        The model is the run file's ``subject_model`` when it has one (the session read the
        file once, before starting the nodes), else ``subject_file`` (default: the paper's).
        """
        path = self.params['subject_file'] or str(config_file(DEFAULT_SUBJECT_FILE))
        if text := self.params['subject_model']:
            return path, subject_from_text(text, f'subject_model of {path}')
        return path, load_subject(path).subject

    def open_ports(self, output_topic: str) -> None:
        """Create the force publisher and the events subscription (not yet the state's)."""
        self.output_topic = output_topic
        self.pub = self.create_publisher(WrenchStamped, output_topic, STREAM_QOS)
        self.events_sub = self.create_subscription(
            String, EVENTS_TOPIC, self._on_event, EVENTS_QOS
        )
        self.invalid = InvalidTrialReporter(self)

    def connect(self, executor: Executor) -> bool:
        """Subscribe to the state once the force has its subscribers and the events a publisher.

        Without the events matched first, a state could be answered for a trial this node has
        not been told of yet (docs/architecture.md, 'Lockstep and realtime').
        """
        return connect_when_matched(
            executor,
            [(self.pub, self.params['min_subscribers'], self.output_topic)],
            self.params['startup_timeout'],
            self._subscribe_state,
            lambda problem: self._error(f'{problem}; answering anyway'),
            inputs=[(self.events_sub, EVENTS_TOPIC)],
            graph_nodes=self.params['graph_nodes'],
            node=self,
        )

    def _subscribe_state(self) -> None:
        self.state_sub = self.create_subscription(
            JointState, STATE_TOPIC, self._on_state, STREAM_QOS
        )

    def _error(self, text: str) -> None:
        self.errors += 1
        self.get_logger().error(text)

    def _on_event(self, msg: String) -> None:
        self.invalid.take_event(self.agent.clock, msg.data, self._error)

    def _on_state(self, msg: JointState) -> None:
        try:
            stamp_ns, *state = read_state(msg)
        except ValueError as error:
            self._error(f'state ignored: {error}')
            return
        values = state[: self.measured]
        valid = all_finite(*values)
        force = self.agent.on_state(stamp_ns, *values) if valid else self.agent.abandon(stamp_ns)
        if not valid and (where := self.agent.clock.locate(stamp_ns)) is not None:
            self.agent.spoiled.append(
                (where.trial.index, f'{NON_FINITE_STATE}: at t = {where.t}; {self.on_invalid}')
            )
        if valid != self._valid_state:
            self._valid_state = valid
            if valid:
                self.get_logger().info(f'state finite again at {stamp_ns} ns')
            else:
                self.get_logger().warning(
                    f'state stamped {stamp_ns} ns is not finite {tuple(values)}; {self.on_invalid}'
                )
        for issue in self.agent.issues:
            self._error(issue)
        for warning in self.agent.warnings:
            self.get_logger().warning(warning)
        for trial, reason in self.agent.spoiled:  # a trial-bound fault: the trial is marked
            self.get_logger().warning(f'trial {trial}: {reason}')
            self.invalid.mark(trial, reason)
        self.agent.issues.clear()
        self.agent.warnings.clear()
        self.agent.spoiled.clear()
        self.pub.publish(wrench_message(stamp_ns, force))
