"""hvroc_automation: the HVROC automation acting on the plant through u_A (B_A = e_f).

Loads a gains file (:func:`hvroc_ros.io.gains_file.load_gains`, checked against the subject
file) or, in condition ``human``, runs with zero output. Follows the trial clock from the task
scheduler's announcements, estimates the state from the measured p, v with
:class:`hvroc_ros.core.automation.AutomationAgent` in each reach's displacement frame and answers
every ``/hvroc/state`` with u_A [N] on ``/hvroc/automation/wrench`` (stamped with the state's
stamp), saturated at ``force_limit``. The logic is
:class:`hvroc_ros.automation.controller.TrialAutomation`.

Refusals, each logged as an error with the output held at 0 N for the whole session: a gains file
for another subject, dt or horizon, an unreadable file, a file whose ``variability`` is not the
session's condition, or condition high/low without a file. A non-finite state gives 0 N and
abandons the trial in progress.
"""

from hvroc_ros.automation.controller import TrialAutomation
from hvroc_ros.contract import CONDITIONS
from hvroc_ros.core.automation import AutomationGains
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.core.plant import build_plant
from hvroc_ros.io.gains_file import GainsFileError, load_gains
from hvroc_ros.ros.answerer import SUBJECT_MODEL, StateAnswerer
from hvroc_ros.ros.messages import AUTOMATION_WRENCH_TOPIC
from hvroc_ros.ros.params import GRAPH_NODES, Param
from hvroc_ros.ros.spin import run_node
from hvroc_ros.trial.events import TrialClock

NODE_NAME = 'hvroc_automation'
PARAMETERS = (
    Param('subject_file', "Subject YAML the gains must have been made for (empty: the paper's)"),
    SUBJECT_MODEL,
    Param('gains_file', 'Automation gains (.npz from hvroc synthesize); empty: zero output'),
    Param('condition', 'Session condition: human (zero output), high or low', choices=CONDITIONS),
    Param('force_limit', 'Saturation of u_A [N]', 1e-3, 1e6),
    Param(
        'min_subscribers', 'Subscribers of the output topic needed before answering [-]', 0, 100
    ),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
    GRAPH_NODES,
)


def _select_gains(
    path: str, subject: SubjectParameters, condition: str
) -> tuple[AutomationGains | None, str | None, str]:
    """Return (gains or None, error or None, description) for the configured file."""
    if condition == 'human':
        if path:
            return None, f'condition human: ignoring gains file {path}; output is 0 N', 'none'
        return None, None, 'none (human-only, output 0 N)'
    if not path:
        return None, f'condition {condition} needs a gains file; output is 0 N', 'none'
    try:
        loaded = load_gains(path, subject)
    except GainsFileError as error:
        return None, f'refusing gains: {error}; output is 0 N', 'refused'
    variability = loaded.metadata.get('variability')
    if variability is not None and variability != condition:
        return (
            None,
            (
                f'refusing gains {path}: made for variability {variability!r}, the '
                f'session condition is {condition!r}; output is 0 N'
            ),
            'refused',
        )
    return loaded.gains, None, f'{path} (N {loaded.gains.horizon})'


class HvrocAutomation(StateAnswerer):
    """The automation node."""

    measured = 2  # the automation measures p and v only (H_A)
    on_invalid = 'output 0 N and no assistance for the rest of this trial'

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **node_kwargs)
        path, subject = self.load_subject()
        gains, problem, description = _select_gains(
            self.params['gains_file'], subject, self.params['condition']
        )
        if problem:
            self._error(problem)
        self.get_logger().info(f'subject {path}; gains: {description}')
        self.agent = TrialAutomation(
            build_plant(subject.plant), gains, TrialClock(subject.dt, self.params['condition']),
            self.params['force_limit'],
        )
        self.open_ports(AUTOMATION_WRENCH_TOPIC)

    @property
    def active(self) -> bool:
        """True if gains are loaded (the output can be non-zero)."""
        return self.agent.gains is not None


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros hvroc_automation``)."""
    run_node(HvrocAutomation, args)


if __name__ == '__main__':
    main()
