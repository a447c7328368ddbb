"""The headless simulated participant: the subject's LQS human acting on the live plant (pure).

Per state of a trial (sample t = 0 .. N-2), in the order of
:func:`hvroc_ros.core.montecarlo.sample_human_trials`:

1. ``u = agent.command(t)`` from the participant's own estimate;
2. ``y = agent.sense(x_t)``: its noisy perception of p, v and the total f on the handle;
3. its muscle filter [f_H, g] moves one step with u and the model's process noise on f and g
   (rows f, g of ``A x + B u + xi + eps C u``; the p and v rows are the sim's, see
   :mod:`hvroc_ros.sim.plant`);
4. ``agent.observe(t, y, u)``.

The answer to state t is f_H at t+1, the human's force on the handle for the next step. Outside
trials, and at t = N-1, the participant is passive: no command and no noise, so its force decays.
With ``reset_at_start`` it is relaxed (f_H = g = 0) for the first sample of each trial, which is
the model's assumption that every reach starts at rest.
"""

import numpy as np

from hvroc_ros.core.human import HumanModel, initial_state
from hvroc_ros.core.montecarlo import LQSAgent, ProcessNoise
from hvroc_ros.core.plant import F, G
from hvroc_ros.trial.events import Location, TrialClock
from hvroc_ros.trial.quality import FIRST_STATE_NOT_SEEN


class SimulatedParticipant:
    """The LQS human of one subject, one trial at a time.

    Parameters
    ----------
    model : HumanModel
        From :func:`hvroc_ros.core.human.solve_human`.
    rng : numpy.random.Generator
        Source of all of the participant's noise.
    """

    def __init__(self, model: HumanModel, rng: np.random.Generator) -> None:
        self.problem = model.problem
        self.rng = rng
        self.agent = LQSAgent(model.problem, model.solution.L, model.solution.K, rng, 1)
        self.process_noise = ProcessNoise(model.problem)
        self.horizon = model.problem.horizon
        self.f_H = 0.0
        self.g = 0.0

    def begin_reach(self, reach: float) -> None:
        """Start a reach of ``reach`` metres: estimate x_0 = [0, 0, 0, 0, reach]."""
        self.agent.reset(initial_state(reach))

    def relax(self) -> None:
        """Set the muscle filter to rest (f_H = g = 0)."""
        self.f_H = 0.0
        self.g = 0.0

    def act(self, t: int, p: float, v: float, f: float, reach: float) -> float:
        """One active transition at sample t from the displacement-frame state; returns f_H'.

        Parameters
        ----------
        t : int
            Sample index, 0 <= t <= N-2.
        p, v, f : float
            Position [m] relative to the reach's start, velocity [m/s], total force [N].
        reach : float
            p_ref [m].
        """
        problem = self.problem
        u = self.agent.command(t)
        y = self.agent.sense(np.array([[p], [v], [f], [self.g], [reach]]))
        own = np.array([[p], [v], [self.f_H], [self.g], [reach]])
        following = problem.A @ own + problem.B @ u + self.process_noise(u, self.rng)
        self.f_H, self.g = float(following[F, 0]), float(following[G, 0])
        self.agent.observe(t, y, u)
        return self.f_H

    def passive(self) -> float:
        """One transition without command or noise; returns f_H'."""
        A = self.problem.A
        self.f_H, self.g = (
            float(A[F, F] * self.f_H + A[F, G] * self.g),
            float(A[G, G] * self.g),
        )
        return self.f_H


class HumanSide:
    """Maps each state of the live plant to the participant's force for the next step.

    Parameters
    ----------
    participant : SimulatedParticipant
    clock : TrialClock
        Fed with the scheduler's events by the node.
    reset_at_start : bool
        Relax the participant for the first sample of every trial.
    """

    def __init__(
        self, participant: SimulatedParticipant, clock: TrialClock, *, reset_at_start: bool
    ) -> None:
        self.participant = participant
        self.clock = clock
        self.reset_at_start = reset_at_start
        self.origin: float | None = None
        self._active_trial: int | None = None
        self._skipped: set[int] = set()
        self.issues: list[str] = []  # errors for the node to log
        self.warnings: list[str] = []
        self.spoiled: list[tuple[int, str]] = []  # (trial, reason): the node marks them invalid

    def on_state(self, stamp_ns: int, p: float, v: float, f: float) -> float:
        """Return f_H [N] for the step after the state stamped ``stamp_ns`` (world p, v, f)."""
        self.clock.observe(stamp_ns)
        where = self.clock.locate(stamp_ns)
        if where is not None and self._enter(where, p):
            trial, t = where.trial, where.t
            if t < min(trial.samples, self.participant.horizon) - 1:
                force = self.participant.act(t, p - self.origin, v, f, trial.target - self.origin)
            else:
                force = self.participant.passive()
        else:
            force = self.participant.passive()
        if self.reset_at_start and self.clock.starting_at(stamp_ns + self.clock.dt_ns):
            self.participant.relax()
            force = 0.0
        return force

    def abandon(self, stamp_ns: int) -> float:
        """Bad input for the state stamped ``stamp_ns``: relax (0 N) and drop its trial."""
        self.clock.observe(stamp_ns)
        where = self.clock.locate(stamp_ns)
        if where is not None:
            self._skipped.add(where.trial.index)
        self.participant.relax()
        return 0.0

    def _enter(self, where: Location, p: float) -> bool:
        """Begin the reach at t = 0; return whether the participant acts in this trial."""
        trial = where.trial
        if trial.index in self._skipped:
            return False
        if where.t == 0:
            self.origin = p
            self._active_trial = trial.index
            self.participant.begin_reach(trial.target - p)
            if trial.samples != self.participant.horizon:
                self.issues.append(
                    f'trial {trial.index}: {trial.samples} samples announced, the subject model '
                    f'has {self.participant.horizon}; acting for the shorter'
                )
            return True
        if self._active_trial != trial.index:
            self._skipped.add(trial.index)
            self.spoiled.append((
                trial.index,
                f'{FIRST_STATE_NOT_SEEN}: first at t = {where.t}; staying passive in this trial',
            ))
            return False
        return True
