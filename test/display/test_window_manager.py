"""Windows in a real X server with a window manager: the break screen windowed and
fullscreen, and a fullscreen pilot session driven with the keyboard.

The break screen program is started as the study starts it (:func:`hvroc_ros.display.break_screen.
break_screen`); the test finds its window with xdotool, grabs it with ImageMagick's ``import``
and compares it pixel for pixel with the frame the program saved (``--png``, drawn off-screen),
then closes it as the study does. The pilot session's keys are pressed with xdotool; its
recorded force is compared with the ramp config/session.yaml documents.
"""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hvroc_ros.analysis.recording import load_recording
from hvroc_ros.display.break_screen import CAPTION, scene_config
from hvroc_ros.display.scene import Palette
from hvroc_ros.io.bag_reader import read_messages
from hvroc_ros.io.node_config import node_defaults
from test.display.xvfb import (
    SCREEN,
    STALL_ERRORS,
    find_window,
    geometry,
    screen_env,
    x_server,
    xdotool,
)

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def x_display():
    yield from x_server(window_manager=True)


def _show(env, stage, mode, png):
    return subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros.display.break_screen', stage, '--mode', mode,
         '--png', str(png)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


@pytest.mark.parametrize('mode', ['windowed', 'fullscreen'])
def test_the_break_window_shows_the_saved_frame_and_closes_on_sigterm(x_display, tmp_path, mode):
    env = screen_env(x_display)
    png, shot = tmp_path / 'frame.png', tmp_path / 'shot.png'
    process = _show(env, 'questionnaires', mode, png)
    window = find_window(env, CAPTION, process)
    time.sleep(0.5)  # a few redraws at 10 Hz
    subprocess.run(['import', '-window', window, str(shot)], env=env, check=True)
    x, y, width, height = geometry(env, window)
    process.terminate()
    assert process.wait(timeout=10) == 0, process.communicate()[1]
    config = scene_config()
    frame = np.asarray(Image.open(png).convert('RGB'))
    seen = np.asarray(Image.open(shot).convert('RGB'))
    if mode == 'windowed':
        assert (width, height) == (config.width_px, config.height_px)
        assert np.array_equal(seen, frame)  # what the participant sees is the frame drawn
    else:
        assert (x, y, width, height) == (0, 0, *SCREEN)  # the whole screen
        # The frame scaled to the screen (aspect kept: 1600 x 900 is 16:9 too), drawn back at
        # the frame's size: the same picture, but for the scaling's edge pixels.
        back = np.asarray(Image.open(shot).convert('RGB').resize(
            (config.width_px, config.height_px), Image.Resampling.NEAREST))
        assert np.all(back == frame, axis=2).mean() > 0.99
        axis = Palette().axis
        assert np.all(seen == axis, axis=2).sum() > np.all(frame == axis, axis=2).sum()


KEY_HOLD_S = 0.7  # s: at 60 N on the 50 kg mass, about 0.2 m, inside the 0.3 m workspace
DISPLAY_CAPTION = 'hvroc participant display'


def test_a_fullscreen_keyboard_pilot_fills_the_screen_and_the_keys_make_the_documented_ramp(
    x_display, tmp_path
):
    env = screen_env(x_display, PYTHONPATH=str(REPO))
    session = subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P92', '--condition',
         'human', '--input', 'keyboard', '--display', 'fullscreen', '--trials', '4', '--out',
         str(tmp_path)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    window = find_window(env, DISPLAY_CAPTION, session)
    time.sleep(1.0)  # the instructions drawn
    xdotool(env, 'windowactivate', '--sync', window)
    xdotool(env, 'key', 'space')  # any key but Escape starts the block
    time.sleep(1.0)
    held = []  # (key, wall time pressed, wall time released) [ns], each taken before xdotool
    for key in ('Right', 'Left'):  # sends it, so no sample can show it earlier
        pressed = time.time_ns()
        xdotool(env, 'keydown', key)
        time.sleep(KEY_HOLD_S)
        released = time.time_ns()
        xdotool(env, 'keyup', key)
        held.append((key, pressed, released))
        time.sleep(KEY_HOLD_S)
    shot = tmp_path / 'fullscreen.png'
    subprocess.run(['import', '-window', window, str(shot)], env=env, check=True)
    geometry_now = geometry(env, window)
    stdout, stderr = session.communicate(timeout=120)
    bag = tmp_path / 'sub-P92' / 'ses-01' / 'run-01'
    errors = load_recording(bag).errors
    assert set(errors) <= STALL_ERRORS, errors  # a stalled VM's input errors are let be
    assert session.returncode == (1 if errors else 0), stdout + stderr[-3000:]
    # A stall's input error marks its trial invalid, so fewer than 4 may be recorded whole.
    assert ' PILOT (keyboard): ' in stdout and '/4 trials recorded' in stdout, stdout
    assert geometry_now == (0, 0, *SCREEN)
    seen = np.asarray(Image.open(shot).convert('RGB'))
    assert seen.shape[:2] == (SCREEN[1], SCREEN[0])
    palette = Palette()
    for role in ('cursor', 'target', 'pilot'):
        assert np.all(seen == getattr(palette, role), axis=2).sum() > 50, role
    # The recorded force against the ramp of config/session.yaml: from a key press, full force
    # after key_ramp_s / dt samples of the input timer, held until the release, then back to 0 N
    # as fast (stamps are the wall clock in realtime).
    settings = node_defaults('display')
    full, ramp_s = settings['key_force'], settings['key_ramp_s']
    forces = np.array([
        (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, msg.wrench.force.x)
        for _, _, msg in read_messages(bag, ['/hvroc/human/wrench'])
    ])
    times, values = forces[:, 0], forces[:, 1]
    step = full * settings['dt'] / ramp_s  # N per sample: the ramp counts the input timer's dt
    ramp = round(full / step)  # samples from 0 to full force
    ends = []  # (first sample of the ramp up, first sample after the ramp down) per key
    for (key, pressed, released), sign in zip(held, (1.0, -1.0), strict=True):
        # X, SDL and a loaded machine delay a key by tens to hundreds of ms: each ramp starts at
        # its first changed sample, then goes sample by sample.
        after = np.flatnonzero(times > pressed)
        up = after[np.flatnonzero(sign * values[after] > 0)[0]]
        rising = sign * np.minimum(full, step * np.arange(1, ramp + 1))
        assert values[up:up + ramp] == pytest.approx(rising), (key, values[up:up + ramp])
        held_from = up + ramp
        down = held_from + np.flatnonzero(values[held_from:] != sign * full)[0]
        assert down - held_from > 8, (key, values[held_from:held_from + 20])  # held at full
        assert released < times[down] < released + 1e9, (key, times[down], released)
        falling = sign * np.maximum(0.0, full - step * np.arange(1, ramp + 1))
        assert values[down:down + ramp] == pytest.approx(falling), (key, values[down:down + ramp])
        assert times[up] - pressed < 1e9
        ends.append((up, down + ramp))
    quiet = values[ends[0][1]:ends[1][0]]
    assert len(quiet) > 8 and np.all(quiet == 0.0)  # released: back to 0 N
