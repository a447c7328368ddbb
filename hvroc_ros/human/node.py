"""sim_human: the headless simulated participant (the subject file's LQS human).

Subscribes to ``/hvroc/state`` and the task events; answers every state with the participant's
force on the handle for the next step, stamped with the state's stamp, on ``wrench_topic``
(default ``/hvroc/human/wrench``; a simulated robot can sit in between later). The logic,
perception noise, estimator, controller and muscle filter with their noise, is
:class:`hvroc_ros.human.participant.HumanSide`; the random stream is seeded.

A state with a non-finite value is not answered from: the participant relaxes its force
(0 N), a warning is logged, and the trial in progress is abandoned (passive until the next)
and marked invalid.
"""

import numpy as np

from hvroc_ros.contract import CONDITIONS
from hvroc_ros.core.human import solve_human
from hvroc_ros.human.participant import HumanSide, SimulatedParticipant
from hvroc_ros.ros.answerer import SUBJECT_MODEL, StateAnswerer
from hvroc_ros.ros.params import GRAPH_NODES, Param
from hvroc_ros.ros.spin import run_node
from hvroc_ros.trial.events import TrialClock

NODE_NAME = 'sim_human'
RNG_STREAM = 2
PARAMETERS = (
    Param('condition', 'Session condition; a trial announced for another is refused',
          choices=CONDITIONS),
    Param('subject_file', "Subject YAML of the simulated participant (empty: the paper's)"),
    SUBJECT_MODEL,
    Param('seed', "Seed of the participant's noise generator [-]", 0, 2**31 - 1),
    Param('wrench_topic', "Topic the participant's force is published on (WrenchStamped)"),
    Param(
        'reset_at_trial_start',
        'Relax the muscle filter (f_H = g = 0) for the first sample of '
        'each trial, as the model assumes every reach starts at rest',
    ),
    Param('min_subscribers', 'Subscribers of the force topic needed before answering [-]', 0, 100),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
    GRAPH_NODES,
)


class SimHuman(StateAnswerer):
    """The simulated participant node."""

    on_invalid = 'relaxing (0 N) and abandoning the trial'

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **node_kwargs)
        path, subject = self.load_subject()
        model = solve_human(subject)
        self.get_logger().info(
            f'subject {path}: dt {subject.dt} s, N {subject.horizon}, '
            f'LQS solved in {model.solution.iterations} iterations'
        )
        rng = np.random.default_rng([self.params['seed'], RNG_STREAM])
        self.agent = HumanSide(
            SimulatedParticipant(model, rng),
            TrialClock(subject.dt, self.params['condition']),
            reset_at_start=self.params['reset_at_trial_start'],
        )
        self.open_ports(self.params['wrench_topic'])


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros sim_human``)."""
    run_node(SimHuman, args)


if __name__ == '__main__':
    main()
