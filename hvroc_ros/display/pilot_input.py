"""A pilot's force on the handle from a mouse, a gamepad or the keyboard (pure, no pygame).

The display window owns the pointer, the keys and the gamepad events, so the display node reads
them (:class:`hvroc_ros.display.render.Renderer`) and these mappings turn them into the force
published on ``/hvroc/human/wrench`` at the study's rate. The constants are the display node's
parameters in ``config/session.yaml`` (``/**/display``); nothing here has a default of its own.

Mappings (x along the task axis, world frame, metres; force in N)
-----------------------------------------------------------------
mouse
    A virtual spring-damper coupling pulls the handle towards the pointer:
    ``F = k (x_pointer - p) - b v``, with the handle's position p and velocity v from the newest
    ``/hvroc/state``. The damper acts on the handle's own velocity: the pointer's velocity,
    differenced from an integer pixel position sampled at 100 Hz, is a train of spikes, and fed
    back it would shake the handle.
gamepad
    The first axis of the first gamepad is the force: ``F = a * full_force`` for |a| above
    the dead zone, 0 inside it (a stick at rest reads a few hundredths).
keyboard
    Left / right arrow held: the force ramps towards ``-/+ full_force`` in ``ramp_s``; released
    (or both held): it ramps back to 0 at the same rate, so a key press is a smooth push.
"""

from dataclasses import dataclass

INPUTS = ('mouse', 'gamepad', 'keyboard')


def pointer_to_world_m(pointer_px: float, width_px: int, span_m: float) -> float:
    """Return the world position of a screen column (inverse of the scene's mapping)."""
    return (pointer_px - width_px / 2) * span_m / width_px


def coupling_force(
    pointer_m: float, handle_m: float, handle_v: float, *, stiffness: float, damping: float
) -> float:
    """Return the mouse coupling's force ``k (x_pointer - p) - b v`` [N]."""
    return stiffness * (pointer_m - handle_m) - damping * handle_v


def axis_force(axis: float, *, full_force: float, deadzone: float) -> float:
    """Return the gamepad force for an axis value in [-1, 1] [N] (0 inside the dead zone)."""
    axis = min(max(axis, -1.0), 1.0)
    return 0.0 if abs(axis) <= deadzone else axis * full_force


def ramp_force(
    force: float, direction: int, elapsed_s: float, *, full_force: float, ramp_s: float
) -> float:
    """Return the keyboard force [N] ``elapsed_s`` after ``force``.

    It moves towards ``direction * full_force`` (direction -1, 0 or +1) at ``full_force /
    ramp_s`` per second and stops there.
    """
    goal = float(max(min(direction, 1), -1)) * full_force
    change = full_force / ramp_s * max(elapsed_s, 0.0)
    return min(goal, force + change) if goal > force else max(goal, force - change)


@dataclass(frozen=True)
class PilotInput:
    """One input's mapping with its constants (the display node's parameters).

    ``reading`` in :meth:`force` is what the window reports for the input: the pointer's
    screen column [px] (mouse), the first axis in [-1, 1] (gamepad), or the arrow keys'
    direction -1, 0, +1 (keyboard).
    """

    kind: str
    mouse_stiffness: float
    mouse_damping: float
    gamepad_force: float
    gamepad_deadzone: float
    key_force: float
    key_ramp_s: float
    width_px: int
    span_m: float

    def force(
        self, reading: float, previous_force: float, handle_m: float, handle_v: float,
        elapsed_s: float,
    ) -> float:
        """Return the force for one sample [N] (``previous_force`` feeds the keyboard ramp)."""
        if self.kind == 'mouse':
            pointer_m = pointer_to_world_m(reading, self.width_px, self.span_m)
            return coupling_force(
                pointer_m, handle_m, handle_v,
                stiffness=self.mouse_stiffness, damping=self.mouse_damping,
            )
        if self.kind == 'gamepad':
            return axis_force(reading, full_force=self.gamepad_force,
                              deadzone=self.gamepad_deadzone)
        return ramp_force(previous_force, int(reading), elapsed_s, full_force=self.key_force,
                          ramp_s=self.key_ramp_s)
