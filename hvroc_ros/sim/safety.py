"""The sim's safety envelope: it clamps the forces on the mass and says so, and never disconnects.

With a person at the robot the mass is what the arm follows, so its forces, speed and position
are what the person feels. Each step the envelope

- clamps the human force f_H to +-``human_force`` and the automation's force share f_A (after
  this step's command u_A) to +-``automation_force``, before the plant moves;
- after the plant moved, holds the speed to +-``speed`` and the position to +-``workspace``,
  where the mass stops as against an inelastic wall (v = 0), instead of stopping the session;
- in realtime, on a stale, missing or non-finite input, ramps the input's last good value to 0
  over ``ramp_time`` (the watchdog) instead of stepping to 0 N.

Every intervention is counted per limit, as episodes (the steps from the first clamped one to
the next unclamped one) and as clamped steps; the node publishes each episode's start as a
"""

from dataclasses import dataclass, field

import numpy as np

from hvroc_ros.trial.guards import Reading

FORCE_LIMITS = ('human_force', 'automation_force')  # held before the plant moves
STATE_LIMITS = ('speed', 'workspace')  # held after it moved
LIMITS = (*FORCE_LIMITS, *STATE_LIMITS, 'watchdog')


@dataclass(frozen=True)
class SafetyLimits:
    """The envelope's limits (the sim's parameters of the same names, ``max_`` prefixed).

    Attributes
    ----------
    human_force, automation_force : float
        Largest |f_H| and |f_A| [N].
    speed : float
        Speed [m/s] beyond which no force may push the mass faster.
    workspace : float
        Largest |p| [m] (world, the axis limit the bridge sends the flange to).
    ramp_time : float
        Seconds over which the watchdog ramps a lost input's last value to 0 (0: a step).
    """

    human_force: float = 300.0
    automation_force: float = 2000.0
    speed: float = 1.5
    workspace: float = 0.3
    ramp_time: float = 0.1


@dataclass(frozen=True)
class Intervention:
    """The first clamped step of an episode.

    Attributes
    ----------
    limit : str
        One of :data:`LIMITS`.
    stamp_ns : int
    value : float
        What crossed the limit: the force asked for [N], the speed [m/s] or position [m], or
        (watchdog) the lost input's last good value [N].
    bound : float
        The limit it was held to (the watchdog's: 0 N, ramped to).
    """

    limit: str
    stamp_ns: int
    value: float
    bound: float


@dataclass
class SafetyEnvelope:
    """Apply :class:`SafetyLimits` step by step (see the module docstring).

    Parameters
    ----------
    limits : SafetyLimits
    dt : float
        Sample time [s] (the watchdog's ramp step).
    """

    limits: SafetyLimits
    dt: float
    episodes: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LIMITS, 0))
    clamped_steps: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LIMITS, 0))
    _active: set[str] = field(default_factory=set)
    _held: dict[str, float] = field(default_factory=dict)
    _lost_steps: dict[str, int] = field(default_factory=dict)

    def watchdog(self, stamp_ns: int, readings: dict[str, Reading]) -> tuple[
            dict[str, float], list[Intervention]]:
        """Return each input's value for this step and the watchdog episode started, if any.

        A good reading passes; a bad one gives the input's last good value faded linearly to 0
        over ``ramp_time``.
        """
        values, lost = {}, None
        ramp = self.limits.ramp_time
        for name, reading in readings.items():
            if reading.ok:
                self._held[name], self._lost_steps[name] = reading.value, 0
                values[name] = reading.value
                continue
            self._lost_steps[name] = self._lost_steps.get(name, 0) + 1
            # rounded: ten steps of 0.01 s end a 0.1 s ramp at exactly 0
            fade = round(1.0 - self._lost_steps[name] * self.dt / ramp, 12) if ramp > 0 else 0.0
            held = self._held.get(name, 0.0)
            values[name] = held * max(0.0, fade)
            if values[name] != 0.0 and lost is None:
                lost = (held, 0.0)
        return values, self._mark({'watchdog': lost} if lost else {}, ('watchdog',), stamp_ns)

    def apply(
        self, stamp_ns: int, human: float, automation: tuple[float, float, float],
    ) -> tuple[float, float, list[Intervention]]:
        """Clamp one step's forces, before the plant moves.

        Parameters
        ----------
        stamp_ns : int
            The step's stamp (for the events).
        human : float
            f_H of the next step [N].
        automation : (u_A, c, g)
            The automation's command and its force share after the step, f_A = c + g u_A.

        Returns
        -------
        human : float
            The clamped f_H [N].
        u_A : float
            The command that gives the clamped f_A.
        started : list of Intervention
            The episodes that started at this step.
        """
        u_A, c, g = automation
        f_A = c + g * u_A
        limits, crossed = self.limits, {}
        new_human = float(np.clip(human, -limits.human_force, limits.human_force))
        if new_human != human:
            crossed['human_force'] = (human, float(np.sign(human)) * limits.human_force)
        new_f_A = float(np.clip(f_A, -limits.automation_force, limits.automation_force))
        if new_f_A != f_A:
            crossed['automation_force'] = (f_A, float(np.sign(f_A)) * limits.automation_force)
            u_A = (new_f_A - c) / g
        return new_human, u_A, self._mark(crossed, FORCE_LIMITS, stamp_ns)

    def bound_state(self, stamp_ns: int, p: float, v: float) -> tuple[
            float, float, list[Intervention]]:
        """Hold the moved mass inside the speed limit and the workspace (there, at rest)."""
        limits, crossed = self.limits, {}
        if abs(v) > limits.speed:
            crossed['speed'] = (v, float(np.sign(v)) * limits.speed)
            v = crossed['speed'][1]
        if abs(p) > limits.workspace:
            crossed['workspace'] = (p, float(np.sign(p)) * limits.workspace)
            p, v = crossed['workspace'][1], 0.0
        return p, v, self._mark(crossed, STATE_LIMITS, stamp_ns)

    def _mark(self, crossed: dict[str, tuple[float, float]], limits: tuple[str, ...],
              stamp_ns: int) -> list[Intervention]:
        started = []
        for limit in limits:
            if limit not in crossed:
                self._active.discard(limit)
                continue
            self.clamped_steps[limit] += 1
            if limit not in self._active:
                self._active.add(limit)
                self.episodes[limit] += 1
                started.append(Intervention(limit, stamp_ns, *crossed[limit]))
        return started

    def summary(self) -> dict[str, dict[str, int]]:
        """Return the counts per limit: ``episodes`` and ``clamped_steps``."""
        return {'episodes': dict(self.episodes), 'clamped_steps': dict(self.clamped_steps)}
