"""The safety envelope's arithmetic, checked by hand (hvroc_ros.sim.safety)."""

import pytest

from hvroc_ros.sim.safety import SafetyEnvelope, SafetyLimits
from hvroc_ros.trial.guards import InputStatus, Reading

LIMITS = SafetyLimits(human_force=100.0, automation_force=50.0, speed=1.0, workspace=0.2,
                      ramp_time=0.1)


def envelope() -> SafetyEnvelope:
    return SafetyEnvelope(LIMITS, dt=0.01)


def test_the_human_force_is_clamped_and_an_episode_counted_once():
    safety = envelope()
    assert safety.apply(0, 120.0, (0.0, 0.0, 1.0))[0] == 100.0
    human, _, started = safety.apply(1, -130.0, (0.0, 0.0, 1.0))
    assert human == -100.0 and started == []  # the same episode goes on
    assert safety.apply(2, 99.0, (0.0, 0.0, 1.0))[0] == 99.0
    _, _, started = safety.apply(3, 101.0, (0.0, 0.0, 1.0))
    assert [(s.limit, s.stamp_ns, s.value, s.bound) for s in started] == [
        ('human_force', 3, 101.0, 100.0)]
    assert safety.summary()['episodes']['human_force'] == 2
    assert safety.summary()['clamped_steps']['human_force'] == 3


def test_the_automation_command_is_cut_to_the_force_share_limit():
    safety = envelope()
    # f_A = c + g u_A = 30 + 0.5 * 60 = 60 N > 50 N: u_A = (50 - 30) / 0.5 = 40
    human, u_A, started = safety.apply(0, 10.0, (60.0, 30.0, 0.5))
    assert (human, u_A) == (10.0, 40.0)
    assert started[0].limit == 'automation_force' and started[0].value == 60.0
    assert safety.apply(1, 10.0, (-200.0, 30.0, 0.5))[1] == (-50.0 - 30.0) / 0.5
    assert safety.apply(2, 0.0, (20.0, 30.0, 0.5))[1] == 20.0  # 40 N: passes


def test_speed_and_workspace_hold_the_moved_mass():
    safety = envelope()
    assert safety.bound_state(0, 0.1, 1.2)[:2] == (0.1, 1.0)
    assert safety.bound_state(1, 0.25, 0.5)[:2] == (0.2, 0.0)  # at the wall, at rest
    p, v, started = safety.bound_state(2, -0.3, -1.5)
    assert (p, v) == (-0.2, 0.0)
    assert [s.limit for s in started] == ['speed']  # the workspace's episode goes on
    assert safety.bound_state(3, 0.0, 0.0)[:2] == (0.0, 0.0)
    assert safety.summary()['episodes'] == {'human_force': 0, 'automation_force': 0, 'speed': 2,
                                            'workspace': 1, 'watchdog': 0}


def test_the_watchdog_fades_a_lost_input_over_the_ramp_time():
    safety = envelope()
    good = {'human': Reading(80.0, InputStatus.OK), 'automation': Reading(0.0, InputStatus.OK)}
    lost = {'human': Reading(0.0, InputStatus.STALE), 'automation': good['automation']}
    assert safety.watchdog(0, good)[0]['human'] == 80.0
    faded = []
    for stamp in range(1, 12):
        values, started = safety.watchdog(stamp, lost)
        faded.append(values['human'])
        assert [s.limit for s in started] == (['watchdog'] if stamp == 1 else [])
    # dt / ramp_time = 0.1 per step: 72, 64, ..., 8, then 0 N from the tenth step on
    assert faded == pytest.approx([80.0 * (1 - 0.1 * k) for k in range(1, 11)] + [0.0])
    assert safety.summary()['clamped_steps']['watchdog'] == 9
    assert safety.watchdog(12, good)[0]['human'] == 80.0  # recovered at once
