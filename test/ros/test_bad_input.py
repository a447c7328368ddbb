"""Bad input to the live nodes: each gives a safe behaviour and says so, never a crash.

NaN / infinite force -> the sim uses 0 N for that step; a stale or missing human force -> 0 N
(realtime: after ``input_timeout``; lockstep: after ``lockstep_timeout``); a gains file for
another subject or condition -> the automation outputs 0 N; a non-finite state -> participant and
automation output 0 N and abandon the trial. Inside a trial the fault spoils that trial only: a
warning and an ``invalid`` event with its reason, not an error that fails the run; what belongs
to no trial (a refused gains file) is an error.
"""

import math
import time

import numpy as np
import pytest
from rclpy.node import Node
from std_msgs.msg import String

from hvroc_ros.automation.node import HvrocAutomation
from hvroc_ros.contract import encode_event
from hvroc_ros.human.node import SimHuman
from hvroc_ros.ros.messages import EVENTS_QOS, EVENTS_TOPIC
from hvroc_ros.ros.spin import spin_until
from hvroc_ros.sim.node import MassDamperSim
from hvroc_ros.task.node import TaskScheduler
from hvroc_ros.task.schedule import ScheduleConfig, TaskSchedule
from test.helpers import SUBJECT_FILE, other_subject, write_test_gains
from test.ros.conftest import INF, NAN, Probe, overrides, settle

pytestmark = pytest.mark.ros
DT_NS = 10_000_000
FORCE = 5.0  # N, the fake participant's answer when it behaves


def short_schedule(samples: int = 20) -> dict:
    return dict(
        trials=1,
        trial_samples=samples,
        start_delay=0.05,
        hold_time=0.05,
        announce_lead=0.03,
        min_subscribers=1,
        progress_every=1,
        top_up_fraction=0.0,  # one trial, spoiled on purpose: no reach appended for it
    )


def run_sim(ros, answer, *, lockstep: bool, samples: int = 20, **sim_params):
    executor, add = ros
    probe = add(Probe(answer=answer, answer_automation=True))
    scheduler = add(TaskScheduler(parameter_overrides=overrides(**short_schedule(samples))))
    sim = add(
        MassDamperSim(
            parameter_overrides=overrides(
                lockstep=lockstep,
                min_subscribers=2,
                startup_timeout=10.0,
                lockstep_followers=['task_scheduler'],
                **sim_params,
            )
        )
    )
    scheduler.connect(executor)
    assert sim.run(executor), 'the sim did not finish the schedule'
    settle(executor, 0.5)
    return probe, sim


def efforts(probe):
    first = probe.states[0][0]
    return {(stamp - first) // DT_NS: f for stamp, _, _, f in probe.states}


@pytest.mark.parametrize('lockstep', [True, False], ids=['lockstep', 'realtime'])
def test_nan_and_inf_forces_count_as_zero(ros, lockstep):
    # In realtime the sim holds the newest answer at each tick, and after a stall of the
    # machine it takes only the newest of the answers that came meanwhile: twenty bad answers,
    # so that no stall shorter than 0.2 s can leave none of them held.
    bad_steps = range(10, 14) if lockstep else range(10, 30)
    bad = {k: (NAN, NAN, INF, -INF)[i % 4] for i, k in enumerate(bad_steps)}
    probe, sim = run_sim(ros, lambda k: bad.get(k, FORCE), lockstep=lockstep,
                         samples=20 if lockstep else 40)
    effort = efforts(probe)
    assert all(
        math.isfinite(p) and math.isfinite(v) and math.isfinite(f) for _, p, v, f in probe.states
    )
    if lockstep:  # exact: the answer to state k is the force of step k+1
        assert [effort[k + 1] for k in sorted(bad)] == [0.0] * 4
        assert effort[15] == FORCE and effort[9] == FORCE
    else:  # zero-order hold: the safety envelope's watchdog fades the last good force
        faded = [effort[k] for k in range(11, 31) if effort[k] != FORCE]
        assert faded and all(0.0 <= f < FORCE for f in faded), faded
        assert faded == sorted(faded, reverse=True), faded  # a ramp down, not a step
    assert sim.errors == 0 and probe.errors('mass_damper_sim') == []
    assert any('human force: not finite' in w for w in probe.warnings('mass_damper_sim'))
    assert probe.invalid('mass_damper_sim') == ['not finite human force']
    assert any('human force: recovered' in m for _, _, m in probe.logs)


def test_stale_force_in_realtime_counts_as_zero(ros):
    probe, _sim = run_sim(
        ros, lambda k: FORCE if k <= 10 else None, lockstep=False, input_timeout=0.05
    )
    effort = efforts(probe)
    last = max(effort)
    assert effort[5] == FORCE
    assert effort[last] == 0.0  # stale long before the end
    assert any('human force: stale' in w for w in probe.warnings('mass_damper_sim'))
    assert probe.invalid('mass_damper_sim') == ['stale human force']


def test_missing_answer_in_lockstep_counts_as_zero_after_the_timeout(ros):
    probe, _sim = run_sim(
        ros, lambda k: FORCE if k <= 5 else None, lockstep=True, samples=10, lockstep_timeout=0.1
    )
    effort = efforts(probe)
    assert effort[6] == FORCE  # the answer to state 5
    assert all(effort[k] == 0.0 for k in range(7, max(effort) + 1))
    assert any('human force: missing' in w for w in probe.warnings('mass_damper_sim'))
    assert probe.invalid('mass_damper_sim') == ['missing human force']


def announce_events(samples: int = 100, start_step: int = 2) -> list[str]:
    schedule = TaskSchedule(
        ScheduleConfig(
            [0.12], -0.12, samples, 0.01, start_delay=start_step * 0.01, condition='low'
        )
    )
    return [encode_event('announce', schedule.trials()[0].fields())]


def connect_and_announce(executor, probe, node) -> None:
    """Connect an answering node to the probe and announce it one trial."""
    node.connect(executor)
    assert spin_until(
        executor, lambda: probe.state_pub.get_subscription_count() >= 1, timeout_s=5.0
    )
    for text in announce_events():
        probe.events_pub.publish(probe_string(text))
    settle(executor, 0.2)


def drive_automation(ros, gains_file, condition='low', states=None):
    """Feed one announced trial of states to the automation node; return its outputs."""
    executor, add = ros
    probe = add(Probe())
    node = add(
        HvrocAutomation(
            parameter_overrides=overrides(
                gains_file=str(gains_file),
                subject_file=str(SUBJECT_FILE),
                condition=condition,
                min_subscribers=1,
                startup_timeout=5.0,
            )
        )
    )
    connect_and_announce(executor, probe, node)
    states = states or [(k, -0.12 + 0.001 * k, 0.05) for k in range(0, 102)]
    for k, p, v in states:
        probe.publish_state(k * DT_NS, p, v)
        settle(executor, 0.002)
    spin_until(executor, lambda: len(probe.forces['automation']) >= len(states), timeout_s=5.0)
    settle(executor, 0.3)
    return probe, node, [u for _, u in probe.forces['automation']]


def probe_string(text):
    from std_msgs.msg import String

    return String(data=text)


def test_automation_with_matching_gains_assists(ros, tmp_path):
    probe, node, outputs = drive_automation(ros, write_test_gains(tmp_path / 'low.npz'))
    assert node.active
    assert any(abs(u) > 1.0 for u in outputs[2:101])
    assert probe.errors('hvroc_automation') == []


@pytest.mark.parametrize(
    'variability, condition, match',
    [
        (None, 'low', 'made for another subject model'),
        ('high', 'low', "variability 'high'"),
    ],
)
def test_automation_refuses_wrong_gains(ros, tmp_path, variability, condition, match):
    subject = other_subject() if variability is None else None
    gains = write_test_gains(tmp_path / 'gains.npz', subject=subject, variability=variability)
    probe, node, outputs = drive_automation(ros, gains, condition=condition)
    assert not node.active
    assert len(outputs) == 102 and set(outputs) == {0.0}
    assert any(match in e and 'output is 0 N' in e for e in probe.errors('hvroc_automation'))


def test_automation_zero_on_non_finite_state(ros, tmp_path):
    states = [(k, -0.12, 0.0) for k in range(0, 10)] + [(10, NAN, 0.0)]
    states += [(k, -0.12, 0.0) for k in range(11, 30)]
    probe, node, outputs = drive_automation(
        ros, write_test_gains(tmp_path / 'low.npz'), states=states
    )
    assert node.active
    assert outputs[2] != 0.0  # assisting at t = 0
    assert set(outputs[10:]) == {0.0}  # abandoned the trial
    assert any('not finite' in w for w in probe.warnings('hvroc_automation'))
    assert probe.invalid('hvroc_automation') == ['non-finite state']


def test_participant_relaxes_on_non_finite_state(ros):
    executor, add = ros
    probe = add(Probe())
    node = add(SimHuman(parameter_overrides=overrides(
        min_subscribers=1, startup_timeout=5.0, condition='low')))  # the announced trial's
    connect_and_announce(executor, probe, node)
    for k in range(0, 40):
        p = NAN if k == 20 else -0.12 + 0.002 * k
        probe.publish_state(k * DT_NS, p, 0.1, 0.0)
        settle(executor, 0.002)
    spin_until(executor, lambda: len(probe.forces['human']) >= 40, timeout_s=5.0)
    settle(executor, 0.3)
    forces = np.array([f for _, f in probe.forces['human']])
    assert np.all(np.isfinite(forces))
    assert np.any(np.abs(forces[2:20]) > 1.0)  # pushing during the reach
    assert forces[20] == 0.0
    assert np.all(np.abs(forces[21:]) < np.abs(forces[19]) + 1e-9)  # passive decay
    assert any('not finite' in w for w in probe.warnings('sim_human'))
    assert probe.invalid('sim_human') == ['non-finite state']


def test_the_participant_follows_the_state_only_once_the_events_have_a_publisher(ros):
    executor, add = ros
    node = add(SimHuman(parameter_overrides=overrides(min_subscribers=0, startup_timeout=10.0)))
    seen_when_published = []

    class LateScheduler(Node):
        """Creates the events publisher 0.3 s into the participant's start-up wait."""

        def __init__(self):
            super().__init__('late_scheduler')
            self.timer = self.create_timer(0.3, self.publish_events)
            self.events_pub = None

        def publish_events(self):
            self.timer.cancel()
            seen_when_published.append(node.state_sub)
            self.events_pub = self.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)

    add(LateScheduler())
    started = time.monotonic()
    assert node.connect(executor)
    assert time.monotonic() - started >= 0.3
    assert seen_when_published == [None]  # no state subscription before the events matched
    assert node.state_sub is not None and node.errors == 0


def test_without_an_events_publisher_the_participant_says_so_and_answers_anyway(ros):
    executor, add = ros
    probe = add(Probe())
    probe.destroy_publisher(probe.events_pub)
    node = add(SimHuman(parameter_overrides=overrides(min_subscribers=0, startup_timeout=0.5)))
    assert not node.connect(executor)
    assert node.state_sub is not None
    settle(executor, 0.2)
    assert any(
        f'0 publishers of {EVENTS_TOPIC} (need 1) after 0.5 s; answering anyway' in error
        for error in probe.errors('sim_human')
    )
