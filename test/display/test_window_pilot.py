"""A pilot session in a real X server: the window, the pointer, the force it makes.

One module-scoped session: Xvfb (the Debian package; the module skips, saying so, only where
Xvfb, xdotool or ImageMagick cannot be had), ``hvroc session --input mouse`` (so ``--display
windowed``) as a subprocess on that screen, and this process as the pilot: it hears the trial
announcements (an observer on ``/hvroc/task/events``, as a person sees the block fall) and moves
the pointer with xdotool along a scripted path, a minimum-jerk reach to each announced target
from its due time, with seeded per-trial jitter in duration and end point (a person's reaches
vary, and identification needs variance), while it takes screenshots with ImageMagick's
``import``. The bag is read back and the recorded human force is compared with the force the
documented coupling ``F = k (x_pointer - p) - b v`` predicts from the commanded pointer
positions (k, b from config/session.yaml) and the recorded handle state: computed here, not by
the node's code. The same bag then goes through ``hvroc identify``.
"""

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from PIL import Image
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from hvroc_ros import contract
from hvroc_ros.analysis.recording import load_recording
from hvroc_ros.display.scene import Palette
from hvroc_ros.io.bag_reader import load_metadata, read_messages
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.subject_file import load_subject
from hvroc_ros.ros.messages import EVENTS_QOS
from test.display.xvfb import STALL_ERRORS, find_window, screen_env, x_server, xdotool

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
README_IMAGES = REPO / 'docs' / 'images'
DISPLAY = node_defaults('display')
STIFFNESS, DAMPING = DISPLAY['mouse_stiffness'], DISPLAY['mouse_damping']
WIDTH_PX, SPAN_M = DISPLAY['width_px'], DISPLAY['span_m']
CAPTION = 'hvroc participant display'
TRIALS = 10  # 5 analysed reaches -0.12 -> +0.12 m, the fewest identification takes; 16 s
MOVE_PERIOD_S = 0.05  # one xdotool move every 50 ms
REACH_S = (0.7, 0.9)  # s, the scripted reach's duration, drawn per trial
END_JITTER_M = 0.01  # m, standard deviation of the scripted end point
IDENTIFY_HORIZON = 30  # samples of each reach fitted: identification in under a minute
SHOT_EVERY_S = 1.3  # a screenshot of the window this often while the session runs
SHOT_FROM_S = 1.0  # the first, once the window has drawn its first frames


@pytest.fixture(scope='module')
def x_display():
    """A fresh Xvfb screen; yields its DISPLAY value."""
    yield from x_server()


class Pilot:
    """The scripted pilot: hears the announcements, says where the pointer is at a wall time."""

    def __init__(self, seed: int = 14) -> None:
        self._rng = np.random.default_rng(seed)
        self._reaches: list[tuple[int, float, float, float]] = []  # due ns, from, to, duration
        self._lock = threading.Lock()
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('pilot_script', context=self.context)
        self.node.create_subscription(String, contract.EVENTS.name, self._on_event, EVENTS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _on_event(self, msg: String) -> None:
        event = contract.decode_event(msg.data)
        if event['phase'] != 'announce':
            return
        with self._lock:
            start = self._reaches[-1][2] if self._reaches else event['start']
            end = event['target'] + self._rng.normal(0.0, END_JITTER_M)
            self._reaches.append((event['due_ns'], start, end, self._rng.uniform(*REACH_S)))

    def pointer_m(self, now_ns: int) -> float:
        """Where the pilot holds the pointer [m]: minimum jerk to the latest due target."""
        with self._lock:
            due = [reach for reach in self._reaches if reach[0] <= now_ns]
            if not due:
                return self._reaches[0][1] if self._reaches else -0.12
            due_ns, start, end, duration = due[-1]
        s = min((now_ns - due_ns) / 1e9 / duration, 1.0)
        return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _column(x_m: float) -> int:
    return round(WIDTH_PX / 2 + x_m * WIDTH_PX / SPAN_M)


@pytest.fixture(scope='module')
def script():
    """The pilot's node, closed even when the session fails (or it would hear later tests)."""
    pilot = Pilot()
    yield pilot
    pilot.close()


@pytest.fixture(scope='module')
def pilot(x_display, script, tmp_path_factory):
    """Run the pilot session while moving the pointer; return its files and the moves made."""
    out = tmp_path_factory.mktemp('pilot')
    env = screen_env(x_display, PYTHONPATH=str(REPO))
    session = subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P90',
         '--condition', 'human', '--input', 'mouse', '--trials', str(TRIALS), '--out',
         str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    window = find_window(env, CAPTION, session)
    time.sleep(SHOT_FROM_S)  # the first frames drawn: the block's instructions
    instructions = out / 'instructions.png'
    subprocess.run(['import', '-window', window, str(instructions)], env=env, check=True)
    # XTEST key press with the pointer in the window (no window manager: focus follows it).
    xdotool(env, 'mousemove', '--window', window, str(_column(-0.12)), '300', 'key', 'space')
    key_ns = time.time_ns()
    moves, shots = [], []  # (wall time [ns] after the move, x [m]); screenshot paths
    started = time.monotonic()
    next_shot = SHOT_FROM_S
    while session.poll() is None:
        elapsed = time.monotonic() - started
        x_m = script.pointer_m(time.time_ns())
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
        'instructions': instructions, 'key_ns': key_ns,
    }


def test_the_session_is_recorded_as_a_pilot_everywhere(pilot):
    # STALL_ERRORS are let be; any other error fails.
    errors = load_recording(pilot['bag']).errors
    assert set(errors) <= STALL_ERRORS, errors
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
    counts = [
        {role: _pixels(shot, getattr(palette, role)) for role in
         ('target', 'cursor', 'pilot', 'block')}
        for shot in pilot['shots']
    ]
    assert all(c['pilot'] > 50 for c in counts), counts  # on every screen
    task = [c for c in counts if c['cursor'] > 50]  # the block running (not its instructions)
    assert len(task) >= 8 and all(c['target'] > 50 for c in task), counts
    mid_reach = [
        shot for shot, c in zip(pilot['shots'], counts, strict=True)
        if c['cursor'] > 50 and c['block'] > 300  # the handle drawn, a block still falling
    ]
    assert len(mid_reach) >= 2, counts
    if os.environ.get('HVROC_UPDATE_SCREENSHOTS'):  # refresh the README's picture by hand
        def off_centre(shot: Path) -> float:  # the handle nearest the middle: mid-reach
            return abs(np.nonzero(_mask(shot, palette.cursor))[1].mean() - WIDTH_PX / 2)

        shutil.copyfile(min(mid_reach, key=off_centre), README_IMAGES / 'pilot_mid_reach.png')


def test_the_block_waits_on_its_instructions_screen_for_a_key(pilot):
    palette = Palette()
    shot = pilot['instructions']
    assert _pixels(shot, palette.axis) > 500  # the instructions' text (the axis colour)
    assert _pixels(shot, palette.pilot) > 50  # the pilot mark is on this screen too
    assert _pixels(shot, palette.target) == _pixels(shot, palette.cursor) == 0  # no task yet
    text = yaml.safe_load((REPO / 'config' / 'instructions.yaml').read_text(encoding='utf-8'))
    assert text['start']  # the screen's prompt, a key to press, comes from the file
    first_state_ns = min(load_recording(pilot['bag']).states)
    assert first_state_ns > pilot['key_ns'] - 50_000_000  # stepping began with the key press
    if os.environ.get('HVROC_UPDATE_SCREENSHOTS'):
        shutil.copyfile(shot, README_IMAGES / 'instructions.png')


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


def test_the_pilot_bag_goes_through_identify_and_gives_a_subject_file(pilot, tmp_path):
    subject = tmp_path / 'pilot_subject.yaml'
    done = subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'identify', str(pilot['bag']), '--horizon',
         str(IDENTIFY_HORIZON), '--out', str(subject)], capture_output=True, text=True,
        env=dict(os.environ, PYTHONPATH=str(REPO)), timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    print(done.stdout.strip().splitlines()[-1])
    loaded = load_subject(subject)
    assert loaded.subject.horizon == IDENTIFY_HORIZON
    assert 'identifying from 5 human-only trials' in done.stdout
