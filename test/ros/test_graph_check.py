"""The sim's start-up check: a foreign endpoint on a contract topic refuses the first step."""

import json

import pytest

from hvroc_ros.sim.node import MassDamperSim
from hvroc_ros.task.node import TaskScheduler
from test.ros.conftest import Probe, overrides
from test.ros.test_bad_input import short_schedule

pytestmark = pytest.mark.ros


def test_a_foreign_publisher_of_the_state_stops_the_sim_before_its_first_step(ros, tmp_path):
    executor, add = ros
    probe = add(Probe(answer=lambda step: 1.0, answer_automation=True))  # node 'test_probe'
    scheduler = add(TaskScheduler(parameter_overrides=overrides(**short_schedule())))
    report = tmp_path / 'report.json'
    sim = add(
        MassDamperSim(
            parameter_overrides=overrides(
                lockstep=True, min_subscribers=2, startup_timeout=10.0,
                lockstep_followers=['task_scheduler'], report_file=str(report),
                graph_nodes=['task_scheduler', 'hvroc_automation', 'mass_damper_sim'],
            )
        )
    )
    scheduler.connect(executor)
    assert not sim.run(executor)
    assert sim.step_index == 0 and probe.states == []
    refusal = json.loads(report.read_text())['refused']
    assert "/hvroc/state: 1 foreign node 'test_probe' publishes it" in refusal
    # The probe answers the human force too, but without the simulated participant that
    # publisher is expected to be outside the graph.
    assert '/hvroc/human/wrench' not in refusal
