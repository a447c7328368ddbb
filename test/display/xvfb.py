"""A fresh Xvfb screen and xdotool for the tests that open real windows.

Xvfb, xdotool, ImageMagick's ``import`` and the openbox window manager are Debian packages that
``.ci/run`` installs; a test that needs them skips, saying which is missing, only where they
cannot be had. A fullscreen window needs a window manager: SDL asks it to fill the screen
(``_NET_WM_STATE_FULLSCREEN``), and on a bare X server the window keeps the scene's size,
centred.
"""

import os
import random
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

SCREEN = (1600, 900)  # px, the virtual screen: larger than the display's 1280 x 720 window
NO_X_SERVER = ':64999'  # a DISPLAY no X server takes: SDL falls back to its offscreen driver
# What a realtime window session logs when the machine stalls, tolerated by name and only these: an
# input older than the sim's input_timeout (0.1 s) or not heard at all yet. The pilot's force is
# published by the display's one thread, which also draws (screenshots grab the X server), and a
# stall of the whole VM takes the automation's input with it (seen in CI, both at once).
STALL_ERRORS = frozenset(
    ('mass_damper_sim', f'{source}: {state}; using 0 N until it recovers')
    for source in ('human force', 'automation input') for state in ('stale', 'missing')
)


def tools(*extra: str) -> dict[str, str]:
    """Return the paths of Xvfb, xdotool, import and ``extra`` programs, or skip the test
    naming what is missing."""
    found = {name: shutil.which(name) for name in ('Xvfb', 'xdotool', 'import', *extra)}
    missing = [name for name, path in found.items() if path is None]
    if missing:
        pytest.skip(f'needs {", ".join(missing)} (apt-get install xvfb xdotool imagemagick '
                    'openbox x11-utils)')
    return found


def x_server(*, window_manager: bool = False) -> Iterator[str]:
    """Start Xvfb on a free display number, and openbox on it if asked; yield its DISPLAY
    value, then stop them.

    The number is drawn at random among the free ones from 100 on, not the lowest free one: a
    second screen started right after the first had stopped can take the same number and refuse
    every client. The server must
    answer a client (``xdotool getdisplaygeometry``) before it is handed out.
    """
    found = tools('openbox', 'xprop') if window_manager else tools()
    taken = {path.name[2:-5] for path in Path('/tmp').glob('.X*-lock')}
    number = random.SystemRandom().choice(
        [n for n in range(100, 1000) if str(n) not in taken]
    )
    errors = tempfile.TemporaryFile()
    read, write = os.pipe()
    server = subprocess.Popen(
        [found['Xvfb'], f':{number}', '-displayfd', str(write), '-screen', '0',
         f'{SCREEN[0]}x{SCREEN[1]}x24', '-nolisten', 'tcp'], pass_fds=(write,),
        stdout=subprocess.DEVNULL, stderr=errors,
    )
    os.close(write)
    with os.fdopen(read) as stream:
        ready = stream.readline().strip()  # Xvfb writes its display number once it is ready
    if not ready:
        server.kill()
        pytest.skip('Xvfb did not start a screen here')
    deadline = time.monotonic() + 30
    while xdotool(screen_env(f':{number}'), 'getdisplaygeometry') != f'{SCREEN[0]} {SCREEN[1]}':
        if time.monotonic() > deadline or server.poll() is not None:
            server.kill()
            errors.seek(0)
            raise AssertionError(f'Xvfb :{number} does not answer: {errors.read()[-2000:]!r}')
        time.sleep(0.1)
    display = f':{number}'
    manager = _start_window_manager(found, display) if window_manager else None
    if window_manager and manager is None:
        # openbox can fail to take a screen (seen with a second openbox on the same screen).
        # Skipping names it, so that a run without the fullscreen checks says so.
        server.kill()
        server.wait()
        pytest.skip(f'openbox did not take the screen {display} in three tries')
    yield display
    for process in (manager, server):
        if process is not None:
            process.terminate()
            process.wait(timeout=10)


def _start_window_manager(found: dict[str, str], display: str) -> subprocess.Popen | None:
    """Start openbox on ``display``; return it once it runs, or None after three tries."""
    for _attempt in range(3):
        manager = subprocess.Popen([found['openbox']], env=screen_env(display),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if _window_manager_runs(found['xprop'], display):
                return manager
            time.sleep(0.1)
        manager.kill()
        manager.wait()
    return None


def _window_manager_runs(xprop: str, display: str) -> bool:
    """Whether a window manager has announced itself on the root window (EWMH)."""
    shown = subprocess.run([xprop, '-root', '_NET_SUPPORTING_WM_CHECK'], env=screen_env(display),
                           capture_output=True, text=True, check=False).stdout
    return 'window id' in shown


def screen_env(display: str, **extra: str) -> dict[str, str]:
    """This process's environment with ``DISPLAY`` set, no headless SDL driver and no Wayland."""
    env = dict(os.environ, DISPLAY=display, **extra)
    env.pop('SDL_VIDEODRIVER', None)  # other tests' headless setting must not hide the window
    env.pop('WAYLAND_DISPLAY', None)  # a desktop's compositor must not take it either
    return env


def xdotool(env: dict[str, str], *words: str) -> str:
    """Run xdotool; return its standard output, stripped."""
    return subprocess.run(
        ['xdotool', *words], env=env, capture_output=True, text=True, check=False
    ).stdout.strip()


def find_window(
    env: dict[str, str], caption: str, process: subprocess.Popen, timeout_s: float = 90.0
) -> str:
    """Return the id of the visible window titled ``caption`` once ``process`` has mapped it.

    ``xdotool search --name`` misses it: SDL writes WM_NAME as UTF8_STRING, which that search
    does not read, while ``getwindowname`` does.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        for window in xdotool(env, 'search', '--onlyvisible', '--class', '').split():
            if xdotool(env, 'getwindowname', window) == caption:
                return window
        time.sleep(0.2)
    process.kill()
    raise AssertionError(f'no window {caption!r}: {process.communicate()[1]!s:.3000}')


def geometry(env: dict[str, str], window: str) -> tuple[int, int, int, int]:
    """Return a window's x, y, width and height [px] on the screen."""
    values = dict(
        line.split('=', 1) for line in xdotool(env, 'getwindowgeometry', '--shell', window)
        .splitlines() if '=' in line
    )
    return tuple(int(values[key]) for key in ('X', 'Y', 'WIDTH', 'HEIGHT'))
