"""mass_damper_sim: the experimental system, a 1-D mass-damper stepped at dt in world coordinates.

Subscribes to the human force (``human_wrench_topic``, default ``/hvroc/human/wrench``), the
automation input (``/hvroc/automation/wrench``, u_A of the force filter) and the task events;
publishes ``/hvroc/state`` once per step. The plant model is
:class:`hvroc_ros.sim.plant.SplitForcePlant` (f = f_H + f_A, process noise on p and v
only in simulated-participant sessions).

Modes
-----
lockstep
    The state stamped k+1 is published only after every input in ``lockstep_inputs`` has
    answered the state stamped k (matched by stamp); same seed, same recording; faster than real
    time. An answer missing for ``lockstep_timeout`` counts as 0 N.
    Flow control: the sim never runs more than ``follower_window`` steps ahead of the
    ``lockstep_followers`` (task scheduler, recorder), which report their progress on
    ``/hvroc/session/progress``; so announcements stay ahead of their steps and the recorder's
    queue stays short.
realtime
    Steps on the wall clock every dt with the newest inputs (zero-order hold), as with a person.
    An input older than ``input_timeout`` counts as 0 N. The loop is the only Python thread of
    this process; late steps are caught up back to back and counted, and a trial whose ticks
    miss more deadlines than ``deadline_miss_budget`` allows, or that holds a gap between two
    ticks over ``deadline_gap_max``, is marked invalid.

A NaN or infinite force is never integrated: it counts as 0 N for that step. A bad input, a
safety intervention or late ticks inside a trial mark that trial invalid (an ``invalid`` event
and a warning: :mod:`hvroc_ros.trial.quality`); the same outside any trial is a warning.
The node stops after the step the scheduler announced as ``finished``.
"""

import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.executors import Executor
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros import contract, graph
from hvroc_ros.contract import CONDITIONS, dt_to_ns, encode_event
from hvroc_ros.core.plant import PlantParameters, build_plant
from hvroc_ros.io.files import write_json
from hvroc_ros.io.status_file import StatusFile
from hvroc_ros.ros.bus import NodeBase
from hvroc_ros.ros.messages import (
    AUTOMATION_WRENCH_TOPIC,
    EVENTS_QOS,
    EVENTS_TOPIC,
    PROGRESS_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    InvalidTrialReporter,
    read_wrench,
    stamp_to_ns,
    state_message,
)
from hvroc_ros.ros.params import GRAPH_NODES, RT_PRIO, Param, declare_parameters, log_parameters
from hvroc_ros.ros.spin import (
    foreign_endpoints_seen,
    matched,
    observe_endpoints,
    request_realtime_priority,
    run_node,
    spin_until,
)
from hvroc_ros.sim.plant import SplitForcePlant
from hvroc_ros.sim.safety import Intervention, SafetyEnvelope, SafetyLimits
from hvroc_ros.trial.events import Location, TrialClock
from hvroc_ros.trial.guards import FollowerWindow, InputGuard, Reading
from hvroc_ros.trial.quality import (
    SAFETY_CLAMP,
    WATCHDOG,
    TrialDeadlines,
    input_reason,
)
from hvroc_ros.trial.timing import DurationRecorder, LoopTimer, bare_loop, timing_warning

NODE_NAME = 'mass_damper_sim'
RNG_STREAM = 1  # np.random.default_rng([seed, RNG_STREAM]); the simulated participant uses 2
INPUTS = ('human', 'automation')
CALIBRATION_STEPS = 100  # periods of the bare timing loop before a realtime run
PARAMETERS = (
    Param('condition', 'Session condition; a trial announced for another is refused',
          choices=CONDITIONS),
    Param('dt', 'Sample time of the plant [s]', 1e-4, 0.1),
    Param('mass', 'Simulated mass m [kg]', 1e-3, 1e4),
    Param('damping', 'Viscous damping d [kg/s]', 0.0, 1e5),
    Param('tau2', 'Force filter time constant of the automation share f_A [s]', 1e-4, 10.0),
    Param('noise_p', 'Process noise std on p per step, sigma_1 [m] (0: none)', 0.0, 1.0),
    Param('noise_v', 'Process noise std on v per step, sigma_2 [m/s] (0: none)', 0.0, 10.0),
    Param('seed', 'Seed of the process noise generator [-]', 0, 2**31 - 1),
    Param('initial_position', 'World position of the mass at start [m]', -1.0, 1.0),
    Param(
        'reset_at_trial_start',
        'Put the mass at rest on the start target at each trial start '
        '(simulated-participant sessions: every reach starts at rest, as the model assumes)',
    ),
    Param(
        'lockstep',
        'Step only when every lockstep input has answered (true) or on the wall '
        'clock with zero-order hold (false)',
    ),
    Param('lockstep_inputs', 'Inputs a lockstep step waits for: human, automation', item_type=str),
    Param(
        'lockstep_followers',
        'Nodes (by name) the lockstep sim never runs far ahead of: '
        'they report progress on /hvroc/session/progress',
        item_type=str,
    ),
    Param(
        'follower_window',
        'Lockstep: largest lead over a follower [steps]; keep it below '
        "the scheduler's announce_lead and the stream depth (100)",
        1,
        90,
    ),
    Param('human_wrench_topic', 'Topic of the human force on the handle (WrenchStamped)'),
    Param(
        'input_timeout',
        'Realtime: age after which an input is stale and counts as 0 N [s]',
        1e-3,
        10.0,
    ),
    Param(
        'lockstep_timeout',
        'Lockstep: wait for an answer at most this long, then 0 N [s]',
        1e-3,
        60.0,
    ),
    Param('startup_timeout', 'Wait at most this long for the graph to connect [s]', 0.1, 600.0),
    Param(
        'ack_timeout',
        'At the end, wait at most this long for every subscriber to take the last states [s]',
        0.1,
        600.0,
    ),
    Param(
        'min_subscribers', 'Subscribers of /hvroc/state needed before the first step [-]', 0, 100
    ),
    Param('report_file', 'Write a JSON run report (steps, rates, timing) here; empty: none'),
    Param(
        'status_file',
        'Replace this JSON live status (step, trial, rate, input delays, errors, safety) every '
        '0.5 s for the operator console; empty: none',
    ),
    Param('max_human_force', 'Safety envelope: largest |human force| on the mass [N]', 1.0, 1e4),
    Param(
        'max_automation_force',
        "Safety envelope: largest |automation force share f_A| on the mass [N]", 1.0, 1e4,
    ),
    Param(
        'max_speed', 'Safety envelope: no force pushes the mass beyond this speed [m/s]',
        0.01, 10.0,
    ),
    Param(
        'workspace_limit', 'Safety envelope: no force pushes the mass beyond this |p| [m]',
        0.01, 10.0,
    ),
    Param(
        'watchdog_ramp',
        'Safety envelope, realtime: a lost input fades to 0 N over this time [s] (0: a step)',
        0.0, 10.0,
    ),
    Param('safety_log_throttle', 'A repeated safety message is logged at most once per period [s]',
          0.0, 600.0),
    RT_PRIO,
    Param(
        'deadline_miss_budget',
        "Realtime: a trial is invalid when more than this share of its ticks miss [-]", 0.0, 1.0,
    ),
    Param(
        'deadline_gap_max',
        'Realtime: a trial is invalid when two of its ticks lie further apart [s]', 1e-3, 10.0,
    ),
    GRAPH_NODES,
)


class MassDamperSim(NodeBase):
    """The simulated mass-damper node; call :meth:`run` with the executor it was added to."""

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = declare_parameters(self, PARAMETERS)
        log_parameters(self, PARAMETERS, self.params)
        params = self.params
        unknown = sorted(set(params['lockstep_inputs']) - set(INPUTS))
        if unknown:
            raise ValueError(f'lockstep_inputs: unknown {unknown}; known {list(INPUTS)}')
        noise = (params['noise_p'], params['noise_v'])
        plant = build_plant(
            PlantParameters(
                dt=params['dt'],
                mass=params['mass'],
                damping=params['damping'],
                tau2=params['tau2'],
            )
        )
        rng = np.random.default_rng([params['seed'], RNG_STREAM]) if any(noise) else None
        self.plant = SplitForcePlant(plant, params['initial_position'], noise, rng)
        self.noisy = any(noise)
        self.dt_ns = dt_to_ns(params['dt'])
        self.trial_clock = TrialClock(params['dt'], params['condition'])
        self.inputs = {
            'human': InputGuard('human force', round(params['input_timeout'] * 1e9)),
            'automation': InputGuard('automation input', round(params['input_timeout'] * 1e9)),
        }
        self.followers = FollowerWindow(
            params['lockstep_followers'], params['follower_window'] * self.dt_ns
        )
        self.errors = 0
        self.late_inputs = dict.fromkeys(INPUTS, 0)
        self.stalls = 0  # lockstep waits for a stalled follower
        self.step_index = 0
        self.epoch_ns = 0
        self.loop_timer = LoopTimer(self.dt_ns)
        self.deadlines = TrialDeadlines(
            self.dt_ns, params['deadline_miss_budget'], round(params['deadline_gap_max'] * 1e9)
        )
        # Per input: lockstep, the round trip from a state's publication to its answer;
        # realtime, the age of the value each step holds.
        self.delays = {name: DurationRecorder() for name in INPUTS}
        self.published_ns = 0
        self.baseline: dict | None = None
        self.status = StatusFile(params['status_file'])
        self.current_trial: Location | None = None  # the newest trial stepped in
        self._rate_mark = (time.monotonic_ns(), 0)  # (time, step) of the last status
        self._p99_mark = 0  # loop timer steps at the last status
        self.started_ns = 0
        self.safety = SafetyEnvelope(
            SafetyLimits(
                params['max_human_force'],
                params['max_automation_force'],
                params['max_speed'],
                params['workspace_limit'],
                params['watchdog_ramp'],
            ),
            params['dt'],
        )
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
        self.input_subs = [
            self.create_subscription(
                WrenchStamped,
                params['human_wrench_topic'],
                lambda msg: self._on_input('human', msg),
                STREAM_QOS,
            ),
            self.create_subscription(
                WrenchStamped,
                AUTOMATION_WRENCH_TOPIC,
                lambda msg: self._on_input('automation', msg),
                STREAM_QOS,
            ),
        ]
        self.events_sub = self.create_subscription(
            String, EVENTS_TOPIC, self._on_event, EVENTS_QOS
        )
        self.invalid = InvalidTrialReporter(self)
        self.progress_sub = self.create_subscription(
            Header,
            PROGRESS_TOPIC,
            lambda msg: self.followers.report(msg.frame_id, stamp_to_ns(msg.stamp)),
            STREAM_QOS,
        )

    # -- callbacks ---------------------------------------------------------------------------

    def _on_input(self, name: str, msg: WrenchStamped) -> None:
        # A non-finite value is latched as 0 N and reported when the step uses it (_advance).
        stamp_ns, force = read_wrench(msg)
        self.inputs[name].receive(force, stamp_ns, time.monotonic_ns())

    def _on_event(self, msg: String) -> None:
        self.invalid.take_event(self.trial_clock, msg.data, self._error)

    def _error(self, text: str) -> None:
        self.errors += 1
        self.get_logger().error(text)

    # -- stepping ----------------------------------------------------------------------------

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current state [ns]."""
        return self.epoch_ns + self.step_index * self.dt_ns

    def _publish(self) -> None:
        self.trial_clock.observe(self.stamp_ns)
        plant = self.plant
        self.state_pub.publish(state_message(self.stamp_ns, plant.p, plant.v, plant.effort))
        self.published_ns = time.monotonic_ns()

    def _advance(self, readings: dict[str, Reading]) -> None:
        for name, reading in readings.items():
            report = self.inputs[name].report(reading)
            if report and reading.ok:
                self.get_logger().info(report)
            elif report:  # the trial it spoils is marked below
                self.get_logger().warning(report)
        where = self.trial_clock.locate(self.stamp_ns)
        if where is not None:
            self.current_trial = where
        bad = [name for name, reading in readings.items() if not reading.ok]
        if where is not None and bad:
            status = readings[bad[0]].status.value
            self.invalid.mark(
                where.trial.index,
                f'{input_reason(bad[0], status)}: from t = {where.t}'
                + (f' (also {", ".join(bad[1:])})' if bad[1:] else ''),
            )
        noisy = self.noisy and where is not None and where.t < where.trial.samples - 1
        human, automation = self._enveloped(readings)
        self.plant.step(automation, human, noisy=noisy)
        self.step_index += 1
        starting = self.trial_clock.starting_at(self.stamp_ns)
        if starting is not None and self.params['reset_at_trial_start']:
            self.plant.reset(starting.start)
        plant = self.plant
        plant.p, plant.v, bounded = self.safety.bound_state(self.stamp_ns, plant.p, plant.v)
        self._report_safety(bounded)
        self._publish()
        if self.status.due():
            self._write_status(finished=False)

    def _enveloped(self, readings: dict[str, Reading]) -> tuple[float, float]:
        """Return the human force and the automation command the safety envelope lets through.

        The watchdog's ramp is for a person's input (realtime); in lockstep a missing answer is
        a fault of the simulation and counts as 0 N, as it always did.
        """
        plant, stamp = self.plant, self.stamp_ns
        started: list[Intervention] = []  # the watchdog's
        if self.params['lockstep']:
            values = {name: reading.value for name, reading in readings.items()}
        else:
            values, started = self.safety.watchdog(stamp, readings)
        human, automation, crossed = self.safety.apply(
            stamp, values['human'], (values['automation'], *plant.automation_share()),
        )
        self._report_safety(started + crossed)
        return human, automation

    def _report_safety(self, interventions: list[Intervention]) -> None:
        for intervention in interventions:
            where = self.trial_clock.locate(intervention.stamp_ns)
            if where is not None:
                kind = WATCHDOG if intervention.limit == 'watchdog' else SAFETY_CLAMP
                self.invalid.mark(
                    where.trial.index,
                    f'{kind}: {intervention.limit} {intervention.value:.4g} held to '
                    f'{intervention.bound:.4g} at t = {where.t}',
                )
            self.invalid.publish(encode_event('safety', {
                'node': NODE_NAME, 'limit': intervention.limit, 'stamp_ns': intervention.stamp_ns,
                'value': intervention.value, 'bound': intervention.bound,
            }))
            self.get_logger().warning(
                f'safety: {intervention.limit} {intervention.value:.4g} held to '
                f'{intervention.bound:.4g} at {intervention.stamp_ns} ns',
                throttle_duration_sec=self.params['safety_log_throttle'],
            )

    def _write_status(self, *, finished: bool) -> None:
        """Write the live status: what the operator console shows of this run so far.

        The rate and the realtime p99 period are over the steps since the previous status, so
        a stall shows at once and a long run costs no more per status than a short one; the
        final status's are over the whole run, as in the report.
        """
        now = time.monotonic_ns()
        mark_ns, mark_step = (self.started_ns, 0) if finished else self._rate_mark
        self._rate_mark = (now, self.step_index)
        timer_steps, self._p99_mark = self._p99_mark, self.loop_timer.steps
        where = self.current_trial
        realtime = not self.params['lockstep']
        self.status.write({
            'mode': 'realtime' if realtime else 'lockstep',
            'steps': self.step_index,
            'wall_s': (now - self.started_ns) / 1e9 if self.started_ns else 0.0,
            'trial': where.trial.index if where else None,
            'trial_sample': where.t if where else 0,
            'trial_samples': where.trial.samples if where else 0,
            'steps_per_s': (self.step_index - mark_step) / max((now - mark_ns) / 1e9, 1e-9),
            'period_p99_ms': (
                self.loop_timer.period_p99_ms(0 if finished else timer_steps) if realtime
                else None
            ),
            'input_kind': 'age' if realtime else 'round_trip',
            'inputs_ms': {name: recorder.latest() for name, recorder in self.delays.items()},
            'errors': self.errors,
            'safety': sum(self.safety.summary()['episodes'].values()),
            'invalid': len(self.trial_clock.invalid),
            'finished': finished,
        })

    def _wait_for_graph(self, executor: Executor) -> bool:
        publishers = [(self.state_pub, self.params['min_subscribers'])]
        subscriptions = [self.events_sub, *self.input_subs]
        followers = len(self.followers.progress) if self.params['lockstep'] else 0

        def ready() -> bool:
            return (
                matched(publishers, subscriptions)
                and self.progress_sub.get_publisher_count() >= followers
                and not self._missing_subscriptions()
            )

        return spin_until(executor, ready, timeout_s=self.params['startup_timeout'])

    def _missing_subscriptions(self) -> list[str]:
        """Return the subscriptions of the session not in the graph yet (none without a table)."""
        names = self.params['graph_nodes']
        if not names:
            return []
        observed = observe_endpoints(self, contract.TOPICS)
        return graph.missing_subscriptions(graph.mode_from_nodes(names), observed)

    def run(self, executor: Executor) -> bool:
        """Wait for the graph, then step until the session is finished; True if it finished."""
        if not self._wait_for_graph(executor):
            self._error(
                f'graph not connected after {self.params["startup_timeout"]} s: '
                f'{self.state_pub.get_subscription_count()} subscribers of {STATE_TOPIC} '
                f'(need {self.params["min_subscribers"]}), publishers '
                f'{[s.get_publisher_count() for s in self.input_subs]} of the inputs, '
                f'{self.events_sub.get_publisher_count()} of {EVENTS_TOPIC}; '
                f'{graph.problem_summary(self._missing_subscriptions()) or "all subscribed"}'
            )
            return False
        foreign = foreign_endpoints_seen(self, executor, self.params['graph_nodes'])
        if foreign:
            refusal = (
                'another graph on this DDS domain, refusing to step: '
                f'{graph.problem_summary(foreign)}'
            )
            self._error(refusal)
            self._write_report({'refused': refusal, 'finished': False, 'steps': 0})
            return False
        lockstep = self.params['lockstep']
        if not lockstep:  # this interpreter's bare loop, the baseline of the realtime figures
            self.baseline = bare_loop(self.params['dt'], CALIBRATION_STEPS).as_dict()
        self.epoch_ns = 0 if lockstep else self.get_clock().now().nanoseconds
        self.get_logger().info(
            f'starting ({"lockstep" if lockstep else "realtime"}), epoch {self.epoch_ns} ns'
        )
        started = time.monotonic()
        self.started_ns = time.monotonic_ns()
        self._rate_mark = (self.started_ns, 0)
        self._publish()
        finished = self._run_lockstep(executor) if lockstep else self._run_realtime(executor)
        # The report is written as soon as the stepping ends, so that it survives a kill during
        # the wait below or while the node leaves the graph.
        report = self._report(finished, time.monotonic() - started)
        # The last states may still be in flight (the recorder follows up to follower_window
        # steps behind); once this process exits, what no subscriber has acknowledged is lost.
        ack_timeout = self.params['ack_timeout']
        if not self.state_pub.wait_for_all_acked(Duration(seconds=ack_timeout)):
            self._error(
                f'the last states were not acknowledged by every subscriber of {STATE_TOPIC} '
                f'within {ack_timeout} s; the bag may miss them'
            )
            # The report and the final status count that error too, as they did when written
            # after the wait.
            self._write_end({**report, 'errors': self.errors}, finished)
        return finished

    def _run_lockstep(self, executor: Executor) -> bool:
        waited = {name: self.inputs[name] for name in self.params['lockstep_inputs']}
        timeout_ns = round(self.params['lockstep_timeout'] * 1e9)
        # The first answers cross every link of the chain for the first time (transient-local
        # history, a late match), so they get the start-up timeout.
        first_timeout_ns = round(self.params['startup_timeout'] * 1e9)
        while rclpy.ok():
            stamp = self.stamp_ns
            wait_ns = first_timeout_ns if self.step_index == 0 else timeout_ns
            deadline = time.monotonic_ns() + wait_ns
            while rclpy.ok() and not all(g.has_answer(stamp) for g in waited.values()):
                remaining = deadline - time.monotonic_ns()
                if remaining <= 0:
                    break
                executor.spin_once(timeout_sec=remaining / 1e9)
            for name, guard in waited.items():
                if guard.stamp_ns == stamp:
                    self.delays[name].record(guard.received_ns - self.published_ns)
            if self.trial_clock.is_finished(stamp):
                return True
            self._wait_for_followers(
                executor, stamp + self.dt_ns, time.monotonic_ns() + timeout_ns
            )
            now = time.monotonic_ns()
            self._advance(
                {
                    name: guard.matching(stamp) if name in waited else guard.hold(now)
                    for name, guard in self.inputs.items()
                }
            )
        return False

    def _wait_for_followers(self, executor: Executor, next_stamp: int, deadline: int) -> None:
        """Hold the next state while a follower is more than the window behind.

        A follower that is behind but still in the graph is stalled, not gone (a stopped
        recorder would otherwise miss every state sent meanwhile), so the sim waits for it as
        long as it takes and says so once; only a follower whose progress publisher has left
        the graph is dropped.
        """
        warned = False
        while rclpy.ok() and self.followers.lagging(next_stamp, self.epoch_ns):
            remaining = deadline - time.monotonic_ns()
            if remaining <= 0:
                lagging = self.followers.lagging(next_stamp, self.epoch_ns)
                alive = set(observe_endpoints(self, [PROGRESS_TOPIC])[PROGRESS_TOPIC][0])
                gone = [name for name in lagging if name not in alive]
                if gone:
                    self.followers.drop(gone)
                    self._error(
                        f'lockstep followers {gone} left the graph; no longer waiting for them'
                    )
                elif not warned:
                    warned = True
                    self.stalls += 1
                    self.get_logger().warning(
                        f'lockstep followers {lagging} more than '
                        f'{self.params["follower_window"]} steps behind for '
                        f'{self.params["lockstep_timeout"]} s but still in the graph; waiting'
                    )
                remaining = round(self.params['lockstep_timeout'] * 1e9)
                deadline = time.monotonic_ns() + remaining
                continue
            executor.spin_once(timeout_sec=remaining / 1e9)

    def _run_realtime(self, executor: Executor) -> bool:
        started = time.monotonic_ns()
        for guard in self.inputs.values():
            guard.start(started)
        deadline = started + self.dt_ns
        while rclpy.ok():
            if self.trial_clock.is_finished(self.stamp_ns):
                return True
            now = time.monotonic_ns()
            if now < deadline:
                executor.spin_once(timeout_sec=(deadline - now) / 1e9)
                continue
            self.loop_timer.record(now, deadline)
            where = self.trial_clock.locate(self.stamp_ns)
            late = self.deadlines.tick(where.trial if where else None, now, deadline)
            if late is not None:
                self.invalid.mark(where.trial.index, late)
            for name, guard in self.inputs.items():  # not the answer to the newest state
                self.late_inputs[name] += guard.stamp_ns != self.stamp_ns
                if guard.received_ns is not None:
                    self.delays[name].record(now - guard.received_ns)
            self._advance({name: guard.hold(now) for name, guard in self.inputs.items()})
            deadline += self.dt_ns
        return False

    def _report(self, finished: bool, wall_s: float) -> dict:
        """Log the run's end, write its report and final status; return the report."""
        steps = self.step_index
        report = {
            'mode': 'lockstep' if self.params['lockstep'] else 'realtime',
            'finished': finished,
            'steps': steps,
            'wall_s': wall_s,
            'steps_per_s': steps / wall_s if wall_s > 0 else 0.0,
            'errors': self.errors,
            'follower_stalls': self.stalls,
            'dt': self.params['dt'],
            'safety': self.safety.summary(),
        }
        kind = 'round_trip' if self.params['lockstep'] else 'age'
        report['inputs'] = {
            name: {'kind': kind, **recorder.stats()} for name, recorder in self.delays.items()
        }
        if not self.params['lockstep']:
            timing = self.loop_timer.stats().as_dict()
            report['timing'] = timing
            report['baseline'] = self.baseline
            report['late_inputs'] = self.late_inputs
            report['timing_warning'] = timing_warning(timing, self.params['dt'])
            if report['timing_warning']:
                self.get_logger().warning(f'timing: {report["timing_warning"]}')
        self.get_logger().info(
            f'{"finished" if finished else "stopped"}: {steps} steps in {wall_s:.2f} s '
            f'({report["steps_per_s"]:.0f} steps/s), {self.errors} errors'
        )
        self._write_end(report, finished)
        return report

    def _write_end(self, report: dict, finished: bool) -> None:
        """Write the run's report and its final status, which must agree."""
        self._write_report(report)
        self._write_status(finished=finished)

    def _write_report(self, report: dict) -> None:
        if self.params['report_file']:
            write_json(self.params['report_file'], report, indent=2)


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros mass_damper_sim``); exit 1 if it did not finish."""

    def drive(node: MassDamperSim, executor: Executor) -> bool:
        if not node.params['lockstep']:  # the wall clock's loop, in a process of its own
            request_realtime_priority(node, node.params['rt_prio'])
        return node.run(executor)

    if not run_node(MassDamperSim, args, drive):
        sys.exit(1)


if __name__ == '__main__':
    main()
