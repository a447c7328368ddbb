"""The automation on the live plant: trial clock, displacement frame, saturation (pure).

Per state of a trial (t = 0 .. N-2) it runs :class:`hvroc_ros.core.automation.AutomationAgent` in
the reach's displacement frame: the origin is the measured p of the trial's first state, so p = 0
at the start and p_ref = target - start (docs/science.md, 'The plant'). The command is
``u_A = command(t)``, clipped to +-``force_limit``; the estimator is then advanced with the clipped
value, because that is what acts on the plant. Outside trials, without gains (condition ``human``)
or after a refused gains file, the output is 0 N.
"""

import numpy as np

from hvroc_ros.core.automation import AutomationAgent, AutomationGains
from hvroc_ros.core.human import initial_state
from hvroc_ros.core.plant import Plant
from hvroc_ros.trial.events import TrialClock
from hvroc_ros.trial.guards import finite_or_none, saturate
from hvroc_ros.trial.quality import FIRST_STATE_NOT_SEEN


class TrialAutomation:
    """Maps each state (world p, v) to the automation input u_A [N] for the same step.

    Parameters
    ----------
    plant : Plant
    gains : AutomationGains or None
        None: human-only, the output is always 0 N.
    clock : TrialClock
    force_limit : float
        Saturation of u_A [N], > 0.
    """

    def __init__(
        self,
        plant: Plant,
        gains: AutomationGains | None,
        clock: TrialClock,
        force_limit: float,
    ) -> None:
        self.plant = plant
        self.gains = gains
        self.clock = clock
        self.force_limit = float(force_limit)
        self.agent = None if gains is None else AutomationAgent(plant, gains, 1)
        self.origin: float | None = None
        self._active_trial: int | None = None
        self._skipped: set[int] = set()
        self.saturated = 0
        self.clipping = False  # the last command was clipped
        self.issues: list[str] = []  # errors for the node to log
        self.warnings: list[str] = []
        self.spoiled: list[tuple[int, str]] = []  # (trial, reason): the node marks them invalid

    def abandon(self, stamp_ns: int) -> float:
        """Bad input for the state stamped ``stamp_ns``: output 0 N and drop its trial."""
        self.clock.observe(stamp_ns)
        where = self.clock.locate(stamp_ns)
        if where is not None:
            self._skipped.add(where.trial.index)
        return 0.0

    def on_state(self, stamp_ns: int, p: float, v: float) -> float:
        """Return u_A [N] answering the state stamped ``stamp_ns``."""
        self.clock.observe(stamp_ns)
        if self.agent is None:
            return 0.0
        where = self.clock.locate(stamp_ns)
        if where is None or where.trial.index in self._skipped:
            return 0.0
        trial, t = where.trial, where.t
        if t == 0:
            self.origin = p
            self._active_trial = trial.index
            self.agent.reset(initial_state(trial.target - p))
        elif self._active_trial != trial.index:
            self._skipped.add(trial.index)
            self.spoiled.append((
                trial.index,
                f'{FIRST_STATE_NOT_SEEN}: first at t = {t}; no assistance in this trial',
            ))
            return 0.0
        if t >= self.gains.horizon - 1:
            return 0.0
        raw = finite_or_none(self.agent.command(t)[0, 0])
        if raw is None:
            self.spoiled.append((trial.index, f'non-finite command: u_A at t = {t}; using 0 N'))
            raw = 0.0
        u_A, clipped = saturate(raw, self.force_limit)
        if clipped and not self.clipping:
            self.warnings.append(
                f'trial {trial.index}, t = {t}: u_A = {raw:.1f} N saturated at '
                f'+-{self.force_limit} N'
            )
        self.clipping = clipped
        self.saturated += clipped
        self.agent.observe(t, np.array([[p - self.origin], [v]]), np.array([[u_A]]))
        return u_A
