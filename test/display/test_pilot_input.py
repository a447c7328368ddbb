"""The pilot's force mappings (pure): mouse coupling, gamepad axis, key ramp."""

import pytest

from hvroc_ros.display.node import NODE_NAME
from hvroc_ros.display.pilot_input import (
    PilotInput,
    axis_force,
    coupling_force,
    pointer_to_world_m,
    ramp_force,
)
from hvroc_ros.display.scene import SceneConfig, world_to_px_x
from hvroc_ros.io.node_config import node_defaults

SHIPPED = node_defaults(NODE_NAME)
CONSTANTS = {name: SHIPPED[name] for name in (
    'mouse_stiffness', 'mouse_damping', 'gamepad_force', 'gamepad_deadzone', 'key_force',
    'key_ramp_s',
)}


def _pilot(kind: str) -> PilotInput:
    return PilotInput(kind, **CONSTANTS, width_px=SHIPPED['width_px'], span_m=SHIPPED['span_m'])


@pytest.mark.parametrize('x_m', [-0.12, 0.0, 0.05, 0.12])
def test_the_pointer_column_maps_back_to_the_world_position_the_scene_draws_there(x_m):
    config = SceneConfig(**{name: SHIPPED[name] for name in (
        'width_px', 'height_px', 'span_m', 'fall_time_s', 'linger_s', 'block_width_m')})
    column = world_to_px_x(config, x_m)
    assert pointer_to_world_m(column, config.width_px, config.span_m) == pytest.approx(x_m)


def test_the_mouse_spring_pulls_towards_the_pointer_and_the_damper_brakes_the_handle():
    k, b = CONSTANTS['mouse_stiffness'], CONSTANTS['mouse_damping']
    assert coupling_force(0.1, 0.0, 0.0, stiffness=k, damping=b) == pytest.approx(0.1 * k)
    assert coupling_force(0.0, 0.0, 0.5, stiffness=k, damping=b) == pytest.approx(-0.5 * b)
    centre = SHIPPED['width_px'] / 2  # the pointer on the centre column is at x = 0
    assert _pilot('mouse').force(centre, 0.0, -0.12, 0.2, 0.01) == pytest.approx(
        0.12 * k - 0.2 * b
    )


def test_the_gamepad_axis_is_a_force_with_a_dead_zone():
    full, zone = CONSTANTS['gamepad_force'], CONSTANTS['gamepad_deadzone']
    assert axis_force(zone / 2, full_force=full, deadzone=zone) == 0.0
    assert axis_force(-0.5, full_force=full, deadzone=zone) == pytest.approx(-0.5 * full)
    assert axis_force(1.7, full_force=full, deadzone=zone) == full  # a bad reading is clipped
    assert _pilot('gamepad').force(0.25, 0.0, 0.0, 0.0, 0.01) == pytest.approx(0.25 * full)


def test_a_held_key_ramps_to_full_force_in_the_ramp_time_and_back_when_released():
    full, ramp = CONSTANTS['key_force'], CONSTANTS['key_ramp_s']
    pilot, dt, force = _pilot('keyboard'), 0.01, 0.0
    steps = round(ramp / dt)
    for step in range(steps):
        force = pilot.force(1.0, force, 0.0, 0.0, dt)
        assert force == pytest.approx(full * (step + 1) / steps)
    assert pilot.force(1.0, force, 0.0, 0.0, dt) == pytest.approx(full)  # stays at full
    assert ramp_force(full, 0, ramp / 2, full_force=full, ramp_s=ramp) == pytest.approx(full / 2)
    assert ramp_force(full, -1, 2 * ramp, full_force=full, ramp_s=ramp) == pytest.approx(-full)
