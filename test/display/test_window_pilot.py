"""A pilot session in a real X server: the window, the pointer, the force it makes (issue 14).

One module-scoped session: Xvfb (the Debian package; the module skips, saying so, only where
Xvfb or xdotool cannot be had), ``hvroc session --input mouse`` (so ``--display windowed``) as a
subprocess on that screen, and this process moving the pointer inside the window along a scripted
path with xdotool while it takes screenshots with ImageMagick's ``import``. The bag is read back
and the recorded human force is compared with the force the documented coupling
``F = k (x_pointer - p) - b v`` predicts from the scripted path (k, b from config/session.yaml)
and the recorded handle state: computed here, not by the node's code.
"""

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hvroc_ros import contract
from hvroc_ros.display.scene import Palette
from hvroc_ros.io.bag_reader import load_metadata, read_messages
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.session.analysis import load_recording

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
README_IMAGES = REPO / 'docs' / 'images'
DISPLAY = node_defaults('display')
STIFFNESS, DAMPING = DISPLAY['mouse_stiffness'], DISPLAY['mouse_damping']
WIDTH_PX, SPAN_M = DISPLAY['width_px'], DISPLAY['span_m']
CAPTION = 'hvroc participant display'
TRIALS = 4  # 1 s start delay + 4 x (1 s reach + 0.5 s hold): about 7 s of stepping
MOVE_PERIOD_S = 0.05  # one xdotool move every 50 ms
REACH_S, HOLD_S = 0.9, 0.6  # the scripted pointer: a smooth reach, then a rest, alternating
SHOT_EVERY_S = 0.6  # a screenshot of the window this often while the session runs
AUTOMATION_START_MISS = 'automation input: missing; using 0 N until it recovers'


def _tools() -> dict[str, str]:
    tools = {name: shutil.which(name) for name in ('Xvfb', 'xdotool', 'import')}
    missing = [name for name, path in tools.items() if path is None]
    if missing:
        pytest.skip(f'needs {", ".join(missing)} (apt-get install xvfb xdotool imagemagick)')
    return tools


@pytest.fixture(scope='module')
def x_display():
    """A fresh Xvfb screen; yields its DISPLAY value."""
    tools = _tools()
    read, write = os.pipe()
    server = subprocess.Popen(
        [tools['Xvfb'], '-displayfd', str(write), '-screen', '0', '1600x900x24', '-nolisten',
         'tcp'], pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as stream:
        number = stream.readline().strip()  # Xvfb writes its display number once it is ready
    if not number:
        server.kill()
        pytest.skip('Xvfb did not start a screen here')
    yield f':{number}'
    server.terminate()
    server.wait(timeout=10)


def pointer_m(t_s: float) -> float:
    """The scripted pointer position [m] at ``t_s`` after the path's start (minimum jerk)."""
    phase, cycle = math.modf(t_s / (REACH_S + HOLD_S))
    start, end = (-0.12, 0.12) if int(cycle) % 2 == 0 else (0.12, -0.12)
    s = min(phase * (REACH_S + HOLD_S) / REACH_S, 1.0)
    return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _column(x_m: float) -> int:
    return round(WIDTH_PX / 2 + x_m * WIDTH_PX / SPAN_M)


def _xdotool(env: dict[str, str], *words: str) -> str:
    return subprocess.run(
        ['xdotool', *words], env=env, capture_output=True, text=True, check=False
    ).stdout.strip()


def _find_window(env: dict[str, str], session: subprocess.Popen, timeout_s: float = 90.0) -> str:
    """Return the display window's id once it is mapped.

    ``xdotool search --name`` misses it: SDL writes WM_NAME as UTF8_STRING, which that search
    does not read, while ``getwindowname`` does.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and session.poll() is None:
        for window in _xdotool(env, 'search', '--onlyvisible', '--class', '').split():
            if _xdotool(env, 'getwindowname', window) == CAPTION:
                return window
        time.sleep(0.2)
    session.kill()
    raise AssertionError(f'no window {CAPTION!r}: {session.communicate()[1][-3000:]}')


@pytest.fixture(scope='module')
def pilot(x_display, tmp_path_factory):
    """Run the pilot session while moving the pointer; return its files and the moves made."""
    out = tmp_path_factory.mktemp('pilot')
    env = dict(os.environ, DISPLAY=x_display, PYTHONPATH=str(REPO))
    env.pop('SDL_VIDEODRIVER', None)  # other tests' headless setting must not hide the window
    session = subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P90',
         '--condition', 'human', '--input', 'mouse', '--trials', str(TRIALS), '--out',
         str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    window = _find_window(env, session)
    moves, shots = [], []  # (wall time [ns] after the move, x [m]); screenshot paths
    started = time.monotonic()
    next_shot = 0.0
    while session.poll() is None:
        elapsed = time.monotonic() - started
        x_m = pointer_m(elapsed)
        moved = subprocess.run(
            ['xdotool', 'mousemove', '--window', window, str(_column(x_m)), '300'], env=env,
            capture_output=True,
        )
        if moved.returncode != 0:  # the window closed: the session is ending
            break
        moves.append((time.time_ns(), _column(x_m) * SPAN_M / WIDTH_PX - SPAN_M / 2))
        if elapsed >= next_shot:
            shot = out / f'shot_{len(shots):02d}.png'
            if subprocess.run(['import', '-window', window, str(shot)], env=env).returncode == 0:
                shots.append(shot)
            next_shot += SHOT_EVERY_S
        time.sleep(max(MOVE_PERIOD_S - (time.monotonic() - started - elapsed), 0.0))
    stdout, stderr = session.communicate()
    assert session.returncode in (0, 1), stderr[-3000:]  # 1: a node logged errors (below)
    session_dir = out / 'sub-P90' / 'ses-01'
    return {
        'summary': stdout.strip(), 'code': session.returncode, 'session_dir': session_dir,
        'bag': session_dir / 'run-01', 'moves': np.array(moves), 'shots': shots,
    }


def test_the_session_is_recorded_as_a_pilot_everywhere(pilot):
    # Known, not the pilot's: a realtime sim's first step can come before the automation's
    # answer to the first state on a loaded machine; that one start-up miss is logged as an
    # error (README, issue 14). Any other error fails.
    errors = load_recording(pilot['bag']).errors
    assert set(errors) <= {('mass_damper_sim', AUTOMATION_START_MISS)}, errors
    assert (' PILOT (mouse): ok, ' in pilot['summary']) == (not errors), pilot['summary']
    assert pilot['code'] == (1 if errors else 0)
    assert f'{TRIALS}/{TRIALS} trials recorded' in pilot['summary']
    sidecar = json.loads((pilot['session_dir'] / 'session.json').read_text())
    assert sidecar['pilot'] is True and sidecar['simulated_participant'] is False
    run = sidecar['runs'][0]
    assert (run['pilot'], run['pilot_input'], run['status']) == (True, 'mouse', 'complete')
    custom = load_metadata(pilot['bag'])['custom_data']
    assert (custom['pilot'], custom['pilot_input']) == ('true', 'mouse')
    assert custom['mode'] == 'realtime'


def _mask(path: Path, colour: tuple[int, int, int]) -> np.ndarray:
    return np.all(np.asarray(Image.open(path).convert('RGB')) == colour, axis=2)


def _pixels(path: Path, colour: tuple[int, int, int]) -> int:
    return int(_mask(path, colour).sum())


def test_the_screenshots_show_the_falling_block_the_targets_the_handle_and_the_pilot_mark(pilot):
    palette = Palette()
    assert len(pilot['shots']) >= 8
    counts = [
        {role: _pixels(shot, getattr(palette, role)) for role in
         ('target', 'cursor', 'pilot', 'block')}
        for shot in pilot['shots']
    ]
    assert all(c['target'] > 50 and c['pilot'] > 50 for c in counts), counts  # every frame
    mid_reach = [
        shot for shot, c in zip(pilot['shots'], counts, strict=True)
        if c['cursor'] > 50 and c['block'] > 300  # the handle drawn, a block still falling
    ]
    assert len(mid_reach) >= 2, counts
    if os.environ.get('HVROC_UPDATE_SCREENSHOTS'):  # refresh the README's picture by hand
        def off_centre(shot: Path) -> float:  # the handle nearest the middle: mid-reach
            return abs(np.nonzero(_mask(shot, palette.cursor))[1].mean() - WIDTH_PX / 2)

        shutil.copyfile(min(mid_reach, key=off_centre), README_IMAGES / 'pilot_mid_reach.png')


def test_the_recorded_force_follows_the_scripted_pointer_through_the_coupling(pilot):
    moves = pilot['moves']
    recording = load_recording(pilot['bag'])
    stamps = np.array(sorted(recording.states))
    p, v = np.array([recording.states[s][:2] for s in stamps]).T
    forces = [
        (msg.header.stamp.sec * contract.NS_PER_S + msg.header.stamp.nanosec, msg.wrench.force.x)
        for _, _, msg in read_messages(pilot['bag'], [contract.HUMAN_WRENCH.name])
    ]
    t, force = np.array(forces).T
    during = (t >= max(stamps[0], moves[0, 0])) & (t <= min(stamps[-1], moves[-1, 0]))
    t, force = t[during], force[during]
    assert len(t) > 400  # the input publishes every dt = 10 ms for the whole session
    # The pointer holds each commanded column until the next move (zero-order hold).
    pointer = moves[np.searchsorted(moves[:, 0], t, side='right') - 1, 1]
    predicted = STIFFNESS * (pointer - np.interp(t, stamps, p)) - DAMPING * np.interp(t, stamps, v)
    correlation = np.corrcoef(predicted, force)[0, 1]
    print(f'force vs coupling prediction: r = {correlation:.4f} over {len(t)} samples, '
          f'force range {force.min():.1f} .. {force.max():.1f} N')
    assert correlation > 0.9
    assert np.ptp(p) > 0.15  # the handle really travelled between the targets


def test_the_run_report_holds_the_flip_timing_the_bag_confirms(pilot):
    run = json.loads((pilot['session_dir'] / 'session.json').read_text())['runs'][0]
    display = run['telemetry']['display']
    recorded = [
        (int(msg.frame_id), msg.stamp.sec + msg.stamp.nanosec * 1e-9)
        for _, _, msg in read_messages(pilot['bag'], [contract.DISPLAY_FLIP.name])
    ]
    frame_ids, flips = (list(column) for column in zip(*recorded, strict=True))
    print(f"display: {display['frames']} frames at {display['rate_hz']:.1f} Hz, "
          f"{display['flips']['misses']} late, flip interval median / p99 / max "
          f"{display['flips']['period_median_ms']:.1f} / {display['flips']['period_p99_ms']:.1f}"
          f" / {display['flips']['period_max_ms']:.1f} ms; data age at a flip median / p99 / max"
          f" {display['data_age']['median_ms']:.1f} / {display['data_age']['p99_ms']:.1f} / "
          f"{display['data_age']['max_ms']:.1f} ms over {display['data_age']['count']} flips")
    # The display is not waited for: its first flips may go out before the recorder has matched
    # its publisher. From then on every flip is in the bag, to the last frame (the recorder
    # stops after the display).
    assert display['frames'] == display['flips']['steps']
    assert frame_ids == list(range(display['frames'] - len(flips), display['frames']))
    assert len(flips) > 0.8 * display['frames']
    assert display['flips']['period_ms'] == pytest.approx(1e3 / DISPLAY['rate_hz'])
    assert display['flips']['period_median_ms'] == pytest.approx(
        1e3 * np.median(np.diff(flips)), rel=0.2
    )
    assert display['rate_hz'] == pytest.approx((len(flips) - 1) / (flips[-1] - flips[0]),
                                               rel=0.05)
    assert 0 < display['data_age']['count'] <= display['frames']
    assert display['data_age']['median_ms'] <= display['data_age']['p99_ms'] <= (
        display['data_age']['max_ms'])
