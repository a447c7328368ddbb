"""Scene geometry (pure): block height, landing at due, columns, cursor, linger, config, pacing."""

import math
from dataclasses import replace

import pytest

from hvroc_ros import contract
from hvroc_ros.display.scene import (
    Block,
    CircleShape,
    FramePacer,
    LineShape,
    RectShape,
    SceneConfig,
    SceneError,
    block_bottom_px,
    block_from_event,
    build_scene,
    is_visible,
    prune_blocks,
    world_to_px_x,
)

# 1000 px for 0.4 m -> 2500 px/m; axis at 500 - 100 = 400 px; a block (height 20 px) falls from
# y = 20 (top edge) to the axis, i.e. its bottom edge travels 400 - 20 - 20 = 360 px in 2 s.
CONFIG = SceneConfig(
    width_px=1000,
    height_px=500,
    span_m=0.4,
    fall_time_s=2.0,
    linger_s=0.5,
    axis_from_bottom_px=100,
    top_margin_px=20,
    block_width_m=0.02,
    block_height_px=20,
)


def test_derived_mapping():
    assert CONFIG.px_per_m == 2500.0
    assert CONFIG.axis_y_px == 400
    assert CONFIG.fall_height_px == 360
    assert CONFIG.fall_px_per_s == 180.0


@pytest.mark.parametrize('time_left', [2.0, 1.5, 1.0, 0.25, 0.0])
def test_block_height_above_axis_is_proportional_to_time_left(time_left):
    now = 100.0
    scene = build_scene(CONFIG, cursor_m=None, blocks=[Block(1, 0.0, now + time_left)], now_s=now)
    (block,) = scene.by_role('block') + scene.by_role('landed')
    assert block.bottom == pytest.approx(400 - 180.0 * time_left, abs=1e-9)
    assert block.height == 20
    assert CONFIG.axis_y_px - block.bottom == pytest.approx(time_left * 180.0, abs=1e-9)


def test_block_appears_at_the_top_margin_fall_time_before_due():
    scene = build_scene(CONFIG, cursor_m=None, blocks=[Block(1, 0.12, 12.0)], now_s=10.0)
    (block,) = scene.by_role('block')
    assert block.y == pytest.approx(CONFIG.top_margin_px)
    early = build_scene(CONFIG, cursor_m=None, blocks=[Block(1, 0.12, 12.0)], now_s=9.999)
    assert early.by_role('block') == ()


def test_block_touches_the_axis_exactly_at_due_and_rests_there():
    due = 7.25
    assert block_bottom_px(CONFIG, due, due) == CONFIG.axis_y_px
    assert block_bottom_px(CONFIG, due, due - 1e-3) < CONFIG.axis_y_px
    at_due = build_scene(CONFIG, cursor_m=None, blocks=[Block(4, -0.12, due)], now_s=due)
    (landed,) = at_due.by_role('landed')
    assert landed.bottom == CONFIG.axis_y_px
    assert landed.colour == CONFIG.palette.landed
    after = build_scene(CONFIG, cursor_m=None, blocks=[Block(4, -0.12, due)], now_s=due + 0.3)
    assert after.by_role('landed')[0].bottom == CONFIG.axis_y_px
    before = build_scene(CONFIG, cursor_m=None, blocks=[Block(4, -0.12, due)], now_s=due - 0.1)
    assert before.by_role('block')[0].colour == CONFIG.palette.block


@pytest.mark.parametrize(('target', 'column'), [(-0.12, 200.0), (0.0, 500.0), (0.12, 800.0)])
def test_block_column_matches_target(target, column):
    scene = build_scene(CONFIG, cursor_m=None, blocks=[Block(2, target, 1.0)], now_s=0.5)
    (block,) = scene.by_role('block')
    assert block.centre_x == pytest.approx(column, abs=1e-9)
    assert block.width == pytest.approx(0.02 * 2500)
    assert block.trial == 2


def test_target_markers_and_axis():
    scene = build_scene(CONFIG, cursor_m=None, blocks=[], now_s=0.0)
    (axis,) = scene.by_role('axis')
    assert isinstance(axis, LineShape)
    assert (axis.x0, axis.y0, axis.x1, axis.y1) == (0.0, 400, 1000, 400)
    markers = scene.by_role('target')
    assert [m.x0 for m in markers] == pytest.approx([200.0, 500.0, 800.0])
    assert all(m.y0 < 400 < m.y1 for m in markers)
    assert scene.by_role('cursor') == ()


@pytest.mark.parametrize(
    ('p', 'x'), [(0.0, 500.0), (0.12, 800.0), (-0.05, 375.0), (0.3, 1000.0), (-0.3, 0.0)]
)
def test_cursor_x_mapping_clamped_to_screen(p, x):
    scene = build_scene(CONFIG, cursor_m=p, blocks=[], now_s=0.0)
    (cursor,) = scene.by_role('cursor')
    assert isinstance(cursor, CircleShape)
    assert cursor.cx == pytest.approx(x)
    assert cursor.cy == CONFIG.axis_y_px
    assert scene.primitives[-1] is cursor  # drawn on top


def test_world_to_px_x():
    assert world_to_px_x(CONFIG, 0.2) == 1000.0
    assert world_to_px_x(CONFIG, -0.2) == 0.0


def test_linger_removal():
    block = Block(9, 0.0, 5.0)
    assert is_visible(CONFIG, block, 5.5)
    assert not is_visible(CONFIG, block, 5.5 + 1e-9)
    assert build_scene(CONFIG, cursor_m=None, blocks=[block], now_s=5.6).by_role('landed') == ()
    other = Block(10, 0.12, 6.0)
    assert prune_blocks(CONFIG, [block, other], 5.5) == [block, other]
    assert prune_blocks(CONFIG, [block, other], 5.6) == [other]
    no_linger = replace(CONFIG, linger_s=0.0)
    assert prune_blocks(no_linger, [block], 5.0) == [block]
    assert prune_blocks(no_linger, [block], 5.0 + 1e-9) == []


def test_scene_is_deterministic_and_ordered():
    blocks = [Block(1, 0.0, 3.0), Block(2, 0.12, 2.0), Block(3, -0.12, 2.5)]
    first = build_scene(CONFIG, cursor_m=0.01, blocks=blocks, now_s=1.9)
    second = build_scene(CONFIG, cursor_m=0.01, blocks=list(reversed(blocks)), now_s=1.9)
    assert first == second
    rects = [p for p in first.primitives if isinstance(p, RectShape)]
    assert [r.trial for r in rects] == [1, 3, 2]  # the earliest due is drawn last (on top)
    assert [type(p).__name__ for p in first.primitives] == (
        ['LineShape'] * 4 + ['RectShape'] * 3 + ['CircleShape']
    )


@pytest.mark.parametrize(
    ('changes', 'message'),
    [
        ({'width_px': 0}, 'width_px must be finite and > 0'),
        ({'height_px': 10.5}, 'height_px must be an int'),
        ({'span_m': -0.3}, 'span_m must be finite and > 0'),
        ({'span_m': math.inf}, 'span_m must be finite'),
        ({'fall_time_s': 0.0}, 'fall_time_s must be finite and > 0'),
        ({'linger_s': -1.0}, 'linger_s must be finite and >= 0'),
        ({'top_margin_px': -1}, 'top_margin_px must be an int >= 0'),
        ({'span_m': 0.2}, r'target -0\.12 m lies outside the span'),
        ({'height_px': 130}, 'no room to fall'),
        ({'block_width_m': 'wide'}, 'block_width_m must be a number'),
        ({'cursor_radius_px': True}, 'cursor_radius_px must be an int'),
    ],
)
def test_bad_config_refused(changes, message):
    with pytest.raises(SceneError, match=message):
        replace(CONFIG, **changes)


TRIAL = {
    'trial': 3,
    'start': -0.12,
    'target': 0.12,
    'condition': 'human',
    'step': 171250,
    'due_ns': 1712_500_000_000,
    'samples': 100,
    'dt': 0.01,
}


def _decoded(phase, **changes):
    return contract.decode_event(contract.encode_event(phase, TRIAL | changes))


def test_block_from_event_takes_the_due_time_from_due_ns():
    assert block_from_event(_decoded('announce', extra='ok')) == Block(3, 0.12, 1712.5)
    assert block_from_event(_decoded('announce', due=0.0)).due_s == 1712.5
    assert block_from_event(_decoded('start')) is None
    assert block_from_event(_decoded('end')) is None
    finished = contract.encode_event('finished', {'trial': 4, 'step': 9, 'due_ns': 90})
    assert block_from_event(contract.decode_event(finished)) is None


def test_node_parameters_have_no_default_in_the_scene():
    with pytest.raises(TypeError, match='span_m'):
        SceneConfig(width_px=100, height_px=100, fall_time_s=1.0, linger_s=0.0, block_width_m=0.01)


def test_frame_pacer_deadlines_skips_and_age():
    pacer = FramePacer(50.0)  # 20 ms
    with pytest.raises(SceneError, match='start'):
        pacer.wait_time(0.0)
    pacer.start(1.0)
    assert pacer.wait_time(0.99) == pytest.approx(0.01)
    first = pacer.frame_done(flip_s=1.002, data_stamp_s=None)
    assert first.frame == 0 and math.isnan(first.interval_s) and math.isnan(first.data_age_s)
    assert not first.stale and first.skipped == 0
    assert pacer.wait_time(1.002) == pytest.approx(0.018)
    second = pacer.frame_done(flip_s=1.021, data_stamp_s=1.015)
    assert second.interval_s == pytest.approx(0.019)
    assert second.data_age_s == pytest.approx(0.006)
    assert not second.stale
    # Late by 2.5 periods: two slots skipped, next deadline on the grid after the flip.
    third = pacer.frame_done(flip_s=1.09, data_stamp_s=1.05)
    assert third.skipped == 2
    assert third.stale and third.data_age_s == pytest.approx(0.04)
    assert pacer.wait_time(1.09) == pytest.approx(0.01)
    summary = pacer.summary()
    assert summary['frames'] == 3 and summary['skipped'] == 2 and summary['stale'] == 1
    assert summary['max_data_age_s'] == pytest.approx(0.04)
    assert summary['rate_hz'] == pytest.approx(2 / 0.088)
    with pytest.raises(SceneError, match='rate_hz'):
        FramePacer(0.0)
