"""Headless screenshot: draw a scene with pygame-ce, read the PNG back, check colours at places."""

import os
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

os.environ['SDL_VIDEODRIVER'] = 'dummy'
os.environ.setdefault('SDL_AUDIODRIVER', 'disk')

import pytest
from PIL import Image  # Pillow comes with matplotlib

from hvroc_ros.display.render import Renderer, RenderError, render_png
from hvroc_ros.display.scene import Block, SceneConfig, build_scene
from test.display.xvfb import NO_X_SERVER, screen_env

CONFIG_FIELDS = dict(
    width_px=480,
    height_px=270,
    span_m=0.36,
    fall_time_s=2.0,
    linger_s=0.5,
    block_width_m=0.03,
    axis_from_bottom_px=60,
    block_height_px=20,
)
CONFIG = SceneConfig(**CONFIG_FIELDS)
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
REPO = Path(__file__).resolve().parents[2]


def _chunks(data):
    """Yield (type, payload) of every PNG chunk, checking each CRC."""
    assert data[:8] == PNG_SIGNATURE
    offset = 8
    while offset < len(data):
        (length,) = struct.unpack('>I', data[offset : offset + 4])
        kind = data[offset + 4 : offset + 8]
        payload = data[offset + 8 : offset + 8 + length]
        (crc,) = struct.unpack('>I', data[offset + 8 + length : offset + 12 + length])
        assert crc == zlib.crc32(kind + payload), f'bad CRC in {kind!r}'
        yield kind, payload
        offset += 12 + length


def _assert_valid_png(path, width, height):
    chunks = list(_chunks(path.read_bytes()))
    kinds = [kind for kind, _ in chunks]
    assert kinds[0] == b'IHDR' and kinds[-1] == b'IEND' and b'IDAT' in kinds
    png_width, png_height = struct.unpack('>II', chunks[0][1][:8])
    assert (png_width, png_height) == (width, height)
    with Image.open(path) as image:
        image.verify()


def _pixels(path):
    with Image.open(path) as image:
        return image.convert('RGB').load(), image.size


def _scene():
    now = 50.0
    blocks = [Block(trial=3, target_m=0.12, due_s=now + 1.0)]
    return build_scene(CONFIG, cursor_m=-0.06, blocks=blocks, now_s=now)


def _check_colours(path, scene):
    pixels, size = _pixels(path)
    assert size == (CONFIG.width_px, CONFIG.height_px)
    palette = CONFIG.palette
    (block,) = scene.by_role('block')
    (cursor,) = scene.by_role('cursor')
    # The block: its centre and points just inside its corners carry the block colour.
    centre = (round(block.centre_x), round(block.y + block.height / 2))
    assert pixels[centre] == palette.block
    for dx, dy in ((2, 2), (block.width - 3, 2), (2, block.height - 3)):
        assert pixels[round(block.x + dx), round(block.y + dy)] == palette.block
    # ... and it sits above its target column, halfway down its fall (1 s of 2 s left).
    assert centre[0] == round(CONFIG.width_px / 2 + 0.12 * CONFIG.px_per_m)
    assert pixels[centre[0], round(block.bottom) + 3] == palette.background
    # The cursor disc, on the axis at p = -0.06 m.
    assert (round(cursor.cx), round(cursor.cy)) == (
        round(CONFIG.width_px / 2 - 0.06 * CONFIG.px_per_m),
        CONFIG.axis_y_px,
    )
    for dx, dy in ((0, 0), (5, 0), (0, -5), (-5, 5)):
        assert pixels[round(cursor.cx) + dx, round(cursor.cy) + dy] == palette.cursor
    # A target marker away from the cursor, the background elsewhere.
    (marker,) = [m for m in scene.by_role('target') if m.x0 == CONFIG.width_px / 2]
    assert pixels[round(marker.x0), round(marker.y0) + 2] == palette.target
    assert pixels[5, 5] == palette.background
    assert pixels[5, CONFIG.axis_y_px] == palette.axis


def test_headless_renderer_screenshot(tmp_path):
    scene = _scene()
    renderer = Renderer(CONFIG, mode='headless')
    try:
        renderer.draw(scene)
        renderer.flip()
        path = renderer.save_png(tmp_path / 'frame.png')
    finally:
        renderer.close()
    _assert_valid_png(path, CONFIG.width_px, CONFIG.height_px)
    _check_colours(path, scene)


def test_off_screen_render_png(tmp_path):
    scene = _scene()
    path = render_png(CONFIG, scene, tmp_path / 'offscreen.png')
    _assert_valid_png(path, CONFIG.width_px, CONFIG.height_px)
    _check_colours(path, scene)


def test_landed_block_colour(tmp_path):
    scene = build_scene(CONFIG, cursor_m=None, blocks=[Block(1, 0.0, 2.0)], now_s=2.2)
    (landed,) = scene.by_role('landed')
    path = render_png(CONFIG, scene, tmp_path / 'landed.png')
    pixels, _ = _pixels(path)
    assert pixels[round(landed.x) + 3, round(landed.bottom) - 4] == CONFIG.palette.landed


def test_bad_mode_and_path_refused(tmp_path):
    with pytest.raises(RenderError, match='display mode must be one of'):
        Renderer(CONFIG, mode='vr')
    renderer = Renderer(CONFIG, mode='headless')
    try:
        with pytest.raises(RenderError, match=r'must end in \.png'):
            renderer.save_png(tmp_path / 'frame.jpg')
        with pytest.raises(RenderError, match='cannot save frame'):
            renderer.save_png(tmp_path / 'missing' / 'frame.png')
    finally:
        renderer.close()


def test_a_window_on_a_driver_that_shows_no_screen_is_refused():
    # This module chose SDL's dummy driver: a window there would be drawn for nobody.
    with pytest.raises(RenderError, match="its 'dummy' video driver, which shows no screen"):
        Renderer(CONFIG, mode='windowed')


def test_a_window_where_sdl_falls_back_to_offscreen_is_refused_after_three_tries():
    # No driver chosen and no X server at DISPLAY: SDL falls back to its offscreen driver, and
    # a session would run its display with no window on the screen.
    env = screen_env(NO_X_SERVER, PYTHONPATH=str(REPO))
    script = (
        'from hvroc_ros.display.render import Renderer, RenderError\n'
        'from hvroc_ros.display.scene import SceneConfig\n'
        'try:\n'
        f"    Renderer(SceneConfig(**{CONFIG_FIELDS!r}), mode='windowed')\n"
        'except RenderError as exc:\n'
        '    print(exc)\n'
    )
    started = time.monotonic()
    shown = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                           text=True, timeout=60, check=True).stdout
    assert "its 'offscreen' video driver, which shows no screen in 3 tries 1 s apart" in shown
    assert f'DISPLAY={NO_X_SERVER!r}' in shown
    assert time.monotonic() - started > 2.0  # two waits between the three tries
