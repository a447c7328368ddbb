"""A whole pilot study under Xvfb, played by a script: run by hand, not part of the suite.

``python -m test.display.pilot_study OUT`` starts Xvfb and ``hvroc study --input mouse`` on it,
and plays the person at the screen: on each block's instructions screen it presses a key, then
it moves the pointer as test_window_pilot.py's scripted pilot does (a minimum-jerk reach to each
announced target, seeded jitter); it answers every questionnaire item on the study's standard
input with a seeded value of the item's scale, and takes a screenshot of each block's
instructions and of each break screen. It prints what the study printed and the files it took.
It takes minutes.
"""

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
DOMAIN = '73'  # the study's pilot blocks and this script's observer share it
os.environ['ROS_DOMAIN_ID'] = DOMAIN  # before rclpy is imported by the pilot below
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from hvroc_ros.display.break_screen import CAPTION as BREAK_CAPTION  # noqa: E402
from test.display.test_window_pilot import (  # noqa: E402
    CAPTION,
    MOVE_PERIOD_S,
    Pilot,
    _column,
)
from test.display.xvfb import screen_env, x_server, xdotool  # noqa: E402

SCALE = re.compile(r'\[([^\]]*)\] [^\n]*\n> $')


def choices(scale: str) -> list[int]:
    """The values of a prompt's scale: ``+2 +1 0 -1 -2``, ``1 2 ... 7`` or ``0, 5, ..., 100``."""
    if '...' in scale:
        first, second, _, last = (int(v) for v in scale.replace(',', ' ').replace(
            '...', '0').split())
        return list(range(first, last + 1, second - first))
    return [int(v) for v in scale.split()]


def answer_forms(study: subprocess.Popen, log: list[str], rng: np.random.Generator) -> None:
    """Echo the study's standard output and answer each item prompt with a value of its scale."""
    buffer = ''
    while (char := study.stdout.read(1)) != '':
        buffer += char
        if char == '\n':
            log.append(buffer.rstrip('\n').split('\n')[-1])
        match = SCALE.search(buffer[-400:])
        if match:
            study.stdin.write(f'{rng.choice(choices(match.group(1)))}\n')
            study.stdin.flush()
            buffer = ''


def windows(env: dict[str, str]) -> dict[str, str]:
    """Visible windows by id: their titles."""
    found = {}
    for window in xdotool(env, 'search', '--onlyvisible', '--class', '').split():
        found[window] = xdotool(env, 'getwindowname', window)
    return found


def play_block(env: dict[str, str], window: str, pilot: Pilot, out: Path, index: int) -> None:
    """Start a block from its instructions, then move the pointer until its window closes."""
    time.sleep(1.0)
    subprocess.run(['import', '-window', window, str(out / f'instructions_{index}.png')],
                   env=env, check=False)
    xdotool(env, 'mousemove', '--window', window, str(_column(-0.12)), '300', 'key', 'space')
    while True:
        moved = subprocess.run(
            ['xdotool', 'mousemove', '--window', window,
             str(_column(pilot.pointer_m(time.time_ns()))), '300'],
            env=env, capture_output=True,
        )
        if moved.returncode != 0:
            return
        time.sleep(MOVE_PERIOD_S)


def main(out: Path) -> int:
    screens = out / 'screens'
    screens.mkdir(parents=True)
    server = x_server()
    env = screen_env(next(server), PYTHONPATH=str(REPO), ROS_DOMAIN_ID=DOMAIN)
    pilot = Pilot()
    errors = (out / 'study_stderr.log').open('w')  # the console's plain lines and any error
    started = time.monotonic()
    study = subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', 'P95', '--input',
         'mouse', '--trials', '40', '--assisted-trials', '6', '--out', str(out / 'data')],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=errors, text=True, env=env,
    )
    log: list[str] = []
    threading.Thread(target=answer_forms, args=(study, log, np.random.default_rng(95)),
                     daemon=True).start()
    seen, blocks, breaks = set(), 0, 0  # seen: the open windows handled (X reuses ids)
    while study.poll() is None:
        shown = windows(env)
        seen &= set(shown)
        for window, title in shown.items():
            if window in seen:
                continue
            if title == CAPTION:
                seen.add(window)
                blocks += 1
                play_block(env, window, pilot, screens, blocks)
            elif title == BREAK_CAPTION:
                seen.add(window)
                breaks += 1
                time.sleep(0.3)
                shot = screens / f'break_{breaks}.png'
                subprocess.run(['import', '-window', window, str(shot)], env=env, check=False)
        time.sleep(0.1)
    elapsed = time.monotonic() - started
    pilot.close()
    next(server, None)
    print('\n'.join(line for line in log if not line.startswith('[')))
    print(f'exit code {study.returncode} after {elapsed:.0f} s; {blocks} blocks played; '
          f'screens: {", ".join(sorted(p.name for p in screens.iterdir()))}')
    return study.returncode


if __name__ == '__main__':
    sys.exit(main(Path(sys.argv[1])))
