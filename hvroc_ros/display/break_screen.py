"""The break screen between a study's blocks: a text on the participant's screen, without ROS.

A block's display closes with its session, so between blocks nothing would be on the screen.
The study (:class:`hvroc_ros.study.procedure.Study`) starts this program as a child process
when a block ends and stops it (SIGTERM) before the next block's display opens with that
block's instructions, so the participant always sees what happens: the next block is being
prepared (identification and synthesis), the questionnaires of the block just done are handed
over, or the study is over. The texts are the ``break`` mapping of ``config/instructions.yaml``
(:func:`hvroc_ros.display.scene.break_for`), translatable as the instructions are. A pilot's
break screen carries the PILOT marker.

Keys and the window's close button do nothing: only the study ends a break, as only the operator
starts the next block. Run ``python -m hvroc_ros.display.break_screen questionnaires --mode
windowed``; ``--png PATH`` also saves the first frame drawn.
"""

import argparse
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.display.render import MODES, Renderer, render_png
from hvroc_ros.display.scene import BREAK_STAGES, SceneConfig, break_for, instructions_scene
from hvroc_ros.io.node_config import node_defaults, read_instructions

CAPTION = 'hvroc break'
REDRAW_PERIOD_S = 0.1  # the window is redrawn (and its events taken) this often
CLOSE_TIMEOUT_S = 5.0  # a break screen that has not closed by then after SIGTERM is killed


def scene_config() -> SceneConfig:
    """Return the display node's scene geometry from ``config/session.yaml`` (its screen)."""
    defaults = node_defaults('display')
    return SceneConfig(**{name: defaults[name] for name in SceneConfig.__dataclass_fields__
                          if name in defaults})


def show_break(
    stage: str,
    *,
    mode: str = 'windowed',
    pilot: bool = False,
    instructions_file: str | None = None,
    png: Path | None = None,
) -> None:
    """Show a stage's break screen until SIGTERM or SIGINT.

    Raises
    ------
    SceneError, ParameterError, RenderError
        If the stage or the instructions file is wrong, or the display cannot be opened.
    """
    config = scene_config()
    scene = instructions_scene(
        config, break_for(read_instructions(instructions_file), stage), now_s=0.0, pilot=pilot
    )
    stop = False

    def handler(signum: int, frame: Any) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    renderer = Renderer(config, mode=mode, caption=CAPTION)
    try:
        if png is not None:
            render_png(config, scene, png)
        while not stop:
            renderer.draw(scene)
            renderer.flip()
            renderer.quit_requested()  # take the window's events; a break ignores them
            time.sleep(REDRAW_PERIOD_S)
    finally:
        renderer.close()


@contextmanager
def break_screen(
    stage: str, *, mode: str, pilot: bool, say: Callable[[str], None]
) -> Iterator[subprocess.Popen]:
    """Show a stage's break screen in a child process while the body runs, then close it.

    A screen that cannot open says why on standard error and the study goes on: the break is
    for the participant, and no data depends on it.
    """
    command = [sys.executable, '-m', __name__, stage, '--mode', mode]
    process = subprocess.Popen([*command, '--pilot'] if pilot else command,
                               stdin=subprocess.DEVNULL)
    try:
        yield process
    finally:
        process.terminate()
        try:
            code = process.wait(timeout=CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            code = process.wait()
        if code not in (0, -signal.SIGTERM):
            say(f'the {stage} break screen exited with code {code}')


def main(argv: list[str] | None = None) -> int:
    """Command line: ``break_screen STAGE [--mode M] [--pilot] [--instructions F] [--png P]``."""
    parser = argparse.ArgumentParser(prog='hvroc_break_screen', description=__doc__.split('\n')[0])
    parser.add_argument('stage', choices=BREAK_STAGES)
    parser.add_argument('--mode', choices=MODES, default='windowed')
    parser.add_argument('--pilot', action='store_true', help='show the PILOT marker')
    parser.add_argument('--instructions', help='instructions YAML (default: the shipped one)')
    parser.add_argument('--png', type=Path, help='also save the first frame as this PNG')
    args = parser.parse_args(argv)
    try:
        show_break(args.stage, mode=args.mode, pilot=args.pilot,
                   instructions_file=args.instructions, png=args.png)
    except HvrocError as error:
        print(f'hvroc_break_screen: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
