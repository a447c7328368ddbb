"""The text screens of config/instructions.yaml: the blocks' instructions and the breaks.

The break screen program runs here headless (SDL's dummy driver) and saves its frame; the same
program in a real X server, windowed and fullscreen, is test_break_window.py.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from hvroc_ros.display.break_screen import scene_config
from hvroc_ros.display.scene import (
    BREAK_STAGES,
    Palette,
    SceneError,
    TextShape,
    break_for,
    instructions_for,
    instructions_scene,
)

REPO = Path(__file__).resolve().parents[2]
SHIPPED = yaml.safe_load((REPO / 'config' / 'instructions.yaml').read_text(encoding='utf-8'))


def _texts(scene) -> list[str]:
    return [p.text for p in scene.primitives if isinstance(p, TextShape)]


def test_every_break_stage_has_its_text_in_the_shipped_file_and_no_start_prompt():
    for stage in BREAK_STAGES:
        screen = break_for(SHIPPED, stage)
        assert screen.title == SHIPPED['break']['title']
        assert list(screen.lines) == SHIPPED['break'][stage] and screen.lines
        assert screen.start == ''
        scene = instructions_scene(scene_config(), screen, now_s=0.0)
        assert _texts(scene) == [screen.title, *screen.lines]  # no prompt: the operator ends it
    assert 'questionnaire' in ' '.join(SHIPPED['break']['questionnaires']).lower()


def test_a_block_screen_ends_with_the_start_prompt_and_text_is_centred():
    config = scene_config()
    screen = instructions_for(SHIPPED, 'high')  # high and low share the assisted text
    assert screen == instructions_for(SHIPPED, 'low')
    scene = instructions_scene(config, screen, now_s=0.0)
    assert _texts(scene)[-1] == SHIPPED['start']
    ys = [p.y for p in scene.primitives if isinstance(p, TextShape)]
    size = config.block_height_px
    # Rows of 1.5 heights (the title two), one empty row before the prompt, centred as a whole.
    total = 1.5 * (2 * size + size * (len(screen.lines) + 2))
    assert ys[0] == pytest.approx((config.height_px - total) / 2)


@pytest.mark.parametrize('document, stage, message', [
    (SHIPPED, 'lunch', "expected a stage of ('prepare', 'questionnaires', 'end')"),
    ({'start': 'x'}, 'end', "expected a mapping 'break'"),
    ({'break': {'title': 'Pause', 'end': 'one string, not a list'}}, 'end', 'list of text'),
    ({'break': {'prepare': ['a']}}, 'prepare', 'needs a text title'),
    ({'break': {'title': 'Pause', 'end': ['a', 3]}}, 'end', 'list of text lines'),
])
def test_a_wrong_break_text_is_refused_naming_the_problem(document, stage, message):
    with pytest.raises(SceneError, match=message.replace('(', r'\(').replace(')', r'\)')):
        break_for(document, stage)


def _program(*args: str, **kwargs) -> subprocess.Popen:
    env = dict(os.environ, SDL_VIDEODRIVER='dummy', PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, '-m', 'hvroc_ros.display.break_screen', *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def test_the_program_draws_its_stage_until_sigterm_and_then_exits_0(tmp_path):
    png = tmp_path / 'break.png'
    process = _program('questionnaires', '--mode', 'headless', '--pilot', '--png', str(png))
    deadline = time.monotonic() + 30
    while not png.exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)  # a few redraws
    assert process.poll() is None, process.communicate()  # it holds the screen
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=10) == 0
    pixels = np.asarray(Image.open(png).convert('RGB'))
    palette = Palette()
    assert pixels.shape == (scene_config().height_px, scene_config().width_px, 3)
    assert np.all(pixels == palette.axis, axis=2).sum() > 500  # the text
    assert np.all(pixels == palette.pilot, axis=2).sum() > 50  # the PILOT mark
    assert np.all(pixels == palette.target, axis=2).sum() == 0  # no task on a break


def test_a_wrong_instructions_file_or_stage_exits_2_with_one_line(tmp_path):
    broken = tmp_path / 'instructions.yaml'
    broken.write_text('human: {title: T, lines: [a]}\nstart: go\n', encoding='utf-8')
    process = _program('end', '--mode', 'headless', '--instructions', str(broken))
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 2
    assert stderr.strip() == "hvroc_break_screen: instructions: expected a mapping 'break'"
    process = _program('lunch', '--mode', 'headless')
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 2 and "invalid choice: 'lunch'" in stderr
