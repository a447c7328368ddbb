"""Draw a :class:`~hvroc_ros.display.scene.Scene` with pygame-ce (headless, windowed, fullscreen).

pygame is imported lazily (:func:`_pygame`), so importing this module costs nothing and prints no
banner. Headless mode sets ``SDL_VIDEODRIVER=dummy`` before the display is initialised: drawing
and PNG dumps work without any screen, which is what the tests and CI use.

Coordinates are rounded half-to-even (Python's ``round``) to whole pixels; the scene keeps
floats so that its geometry is exact.
"""

import os
import sys
import time
from functools import cache
from pathlib import Path
from typing import Any

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.display.scene import (
    CircleShape,
    LineShape,
    Primitive,
    RectShape,
    Scene,
    SceneConfig,
    TextShape,
)
from hvroc_ros.io.files import atomic_writer

MODES = ('headless', 'windowed', 'fullscreen')
# SDL drivers that open no screen: a windowed display on them would show nobody anything.
NO_SCREEN_DRIVERS = ('dummy', 'offscreen')
SCREEN_ATTEMPTS = 3  # tries to reach the screen before giving up (see init_screen_video)
SCREEN_RETRY_S = 1.0


class RenderError(HvrocError, RuntimeError):
    """The display cannot be opened or a frame cannot be drawn or saved."""


def _pygame() -> Any:
    os.environ.setdefault('PYGAME_HIDE_SUPPORT_PROMPT', '1')
    import pygame

    return pygame


def draw_primitives(surface: Any, scene: Scene) -> None:
    """Clear ``surface`` to the scene's background and draw its primitives in order.

    Parameters
    ----------
    surface : pygame.Surface
        Target surface (the display or an off-screen surface).
    scene : Scene
        What to draw.
    """
    pygame = _pygame()
    if not pygame.font.get_init():
        pygame.font.init()
    surface.fill(scene.background)
    for primitive in scene.primitives:
        _draw_one(pygame, surface, primitive)


@cache
def _font(pygame: Any, size_px: int) -> Any:
    """pygame-ce's bundled default font at one size (loaded once, not every frame)."""
    return pygame.font.Font(None, size_px)


def _draw_one(pygame: Any, surface: Any, primitive: Primitive) -> None:
    if isinstance(primitive, RectShape):
        rect = pygame.Rect(
            round(primitive.x), round(primitive.y), round(primitive.width), round(primitive.height)
        )
        pygame.draw.rect(surface, primitive.colour, rect)
    elif isinstance(primitive, CircleShape):
        centre = (round(primitive.cx), round(primitive.cy))
        pygame.draw.circle(surface, primitive.colour, centre, round(primitive.radius))
    elif isinstance(primitive, TextShape):
        surface.blit(
            _font(pygame, primitive.size_px).render(primitive.text, True, primitive.colour),
            (round(primitive.x), round(primitive.y)),
        )
    elif isinstance(primitive, LineShape):
        start = (round(primitive.x0), round(primitive.y0))
        end = (round(primitive.x1), round(primitive.y1))
        pygame.draw.line(surface, primitive.colour, start, end, primitive.width)
    else:
        raise RenderError(f'cannot draw {type(primitive).__name__}')


def init_screen_video(pygame: Any) -> None:
    """Initialise SDL's video on a driver that shows a screen.

    Where SDL cannot reach the X server or the Wayland compositor and no driver was chosen, it
    falls back to its offscreen driver, which draws into memory: a window there is shown to
    nobody. A display node can fall back even when its session's own check, seconds before,
    reached the same X server, and the block then runs with no window on the screen. So a
    fallback is tried again :data:`SCREEN_ATTEMPTS` times, a second apart, then refused.

    Raises
    ------
    RenderError
        If SDL's video cannot be initialised or gives only a driver that shows no screen.
    """
    chosen = os.environ.get('SDL_VIDEODRIVER')
    driver = None
    for attempt in range(1 if chosen else SCREEN_ATTEMPTS):
        if attempt:
            time.sleep(SCREEN_RETRY_S)
        try:
            pygame.display.init()
        except pygame.error as exc:
            raise RenderError(f'no display available for a window ({exc}; is DISPLAY set?)'
                              ) from None
        driver = pygame.display.get_driver()
        if driver not in NO_SCREEN_DRIVERS:
            return
        pygame.display.quit()
    where = ', '.join(
        f'{name}={os.environ[name]!r}' for name in ('DISPLAY', 'WAYLAND_DISPLAY')
        if os.environ.get(name)
    ) or 'neither DISPLAY nor WAYLAND_DISPLAY set'
    tries = '' if chosen else f' in {SCREEN_ATTEMPTS} tries {SCREEN_RETRY_S:g} s apart'
    raise RenderError(
        f'no display available for a window: SDL gave its {driver!r} video driver, which shows '
        f'no screen{tries} ({where})'
    )


def screen_problem() -> str | None:
    """Return why no window can be opened here (no X server, no Wayland), or None if one can.

    Initialises SDL's video the way :class:`Renderer` does and closes it again, so a session can
    refuse ``--display windowed`` before it records anything. On Linux without ``DISPLAY`` or
    ``WAYLAND_DISPLAY`` (and no ``SDL_VIDEODRIVER`` chosen) SDL is not even asked: its probe
    would print its own complaints on stderr beside our one line.
    """
    if sys.platform.startswith('linux') and not any(
        os.environ.get(name) for name in ('DISPLAY', 'WAYLAND_DISPLAY', 'SDL_VIDEODRIVER')
    ):
        return 'no display available for a window (neither DISPLAY nor WAYLAND_DISPLAY is set)'
    pygame = _pygame()
    try:
        init_screen_video(pygame)
    except RenderError as exc:
        return str(exc)
    finally:
        pygame.display.quit()
    return None


def gamepad_count() -> int:
    """Return how many gamepads (SDL joysticks) are connected."""
    pygame = _pygame()
    pygame.joystick.init()
    try:
        return pygame.joystick.get_count()
    finally:
        pygame.joystick.quit()


class Renderer:
    """A pygame-ce display for the falling-block scene.

    Parameters
    ----------
    config : SceneConfig
        Gives the surface size.
    mode : {'headless', 'windowed', 'fullscreen'}
        ``headless`` uses SDL's dummy video driver (no screen; PNG dumps only). ``fullscreen``
        fills the screen, the scene scaled to it with its aspect ratio kept (pointer positions
        are given in the scene's pixels all the same).
    vsync : bool
        Ask for a flip that waits for the vertical blank (windowed/fullscreen only; uses
        ``SCALED``). Ignored in headless mode.
    caption : str
        Window title.
    pilot_input : {'mouse', 'gamepad', 'keyboard'}, optional
        The pilot's input device, read by :meth:`read_input` (the window owns its events).

    Attributes
    ----------
    driver : str
        SDL's video driver the display opened on (``x11``, ``wayland``; ``dummy`` headless).

    Raises
    ------
    RenderError
        If the mode is unknown, SDL cannot open the display or the gamepad is missing.
    """

    def __init__(
        self,
        config: SceneConfig,
        *,
        mode: str = 'headless',
        vsync: bool = False,
        caption: str = 'hvroc',
        pilot_input: str | None = None,
    ) -> None:
        if mode not in MODES:
            raise RenderError(f'display mode must be one of {", ".join(MODES)}, got {mode!r}')
        if mode == 'headless':
            os.environ['SDL_VIDEODRIVER'] = 'dummy'
        pygame = _pygame()
        self._pygame = pygame
        self.config = config
        self.mode = mode
        flags = 0
        if mode != 'headless' and vsync:
            flags |= pygame.SCALED
        if mode == 'fullscreen':
            # The whole screen, whatever its size, the scene scaled to it with its aspect kept:
            # without SCALED, SDL asks for a video mode of the scene's size, and where the
            # screen cannot change its mode (Xvfb, a fixed panel) it only centres a window.
            flags |= pygame.FULLSCREEN | pygame.SCALED
        try:
            if mode == 'headless':
                pygame.display.init()
            else:
                init_screen_video(pygame)
            self.surface = pygame.display.set_mode(
                (config.width_px, config.height_px),
                flags,
                vsync=int(bool(vsync and mode != 'headless')),
            )
        except pygame.error as exc:
            raise RenderError(f'cannot open a {mode} display: {exc}') from None
        self.driver = pygame.display.get_driver()
        pygame.display.set_caption(caption)
        if mode != 'headless':
            # The mouse pilot pulls the handle towards the pointer, so must see it.
            pygame.mouse.set_visible(pilot_input == 'mouse')
        self.pilot_input = pilot_input
        self.key_pressed = False
        self._gamepad = None
        if pilot_input == 'gamepad':
            pygame.joystick.init()
            if pygame.joystick.get_count() == 0:
                raise RenderError('no gamepad connected')
            self._gamepad = pygame.joystick.Joystick(0)

    def read_input(self) -> float:
        """Return the pilot input's reading (:class:`~hvroc_ros.display.pilot_input.PilotInput`).

        The pointer's column [px] (mouse), the first axis [-1, 1] (gamepad), or -1 / 0 / +1 for
        the arrow keys (keyboard). Pumps SDL's events first (without taking them from the queue
        :meth:`quit_requested` reads), so the reading is current between frames.
        """
        pygame = self._pygame
        pygame.event.pump()
        if self.pilot_input == 'mouse':
            return float(pygame.mouse.get_pos()[0])
        if self.pilot_input == 'gamepad':
            return float(self._gamepad.get_axis(0))
        keys = pygame.key.get_pressed()
        return float(int(keys[pygame.K_RIGHT]) - int(keys[pygame.K_LEFT]))

    def draw(self, scene: Scene) -> None:
        """Draw ``scene`` onto the back buffer."""
        draw_primitives(self.surface, scene)

    def flip(self) -> None:
        """Show the back buffer (blocks until the vertical blank when vsync is on)."""
        self._pygame.display.flip()

    def quit_requested(self) -> bool:
        """Process window events; true if the window was closed or Escape pressed.

        Any other key sets :attr:`key_pressed` (the instructions screen waits for one).
        """
        pygame = self._pygame
        requested = False
        for event in pygame.event.get():
            escape = event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE
            requested = requested or event.type == pygame.QUIT or escape
            self.key_pressed = self.key_pressed or (event.type == pygame.KEYDOWN and not escape)
        return requested

    def save_png(self, path: str | os.PathLike) -> Path:
        """Write the current back buffer to ``path`` as PNG and return the path.

        Raises
        ------
        RenderError
            If the file cannot be written.
        """
        target = Path(path)
        if target.suffix.lower() != '.png':
            raise RenderError(f'{target}: frame dumps must end in .png')
        return _save_png(self._pygame, self.surface, target)

    def close(self) -> None:
        """Close the display."""
        self._pygame.display.quit()


def render_png(config: SceneConfig, scene: Scene, path: str | os.PathLike) -> Path:
    """Draw one scene off-screen (no display needed) and save it as PNG.

    Parameters
    ----------
    config : SceneConfig
        Gives the surface size.
    scene : Scene
        What to draw.
    path : path
        PNG to write.
    """
    pygame = _pygame()
    surface = pygame.Surface((config.width_px, config.height_px))
    draw_primitives(surface, scene)
    return _save_png(pygame, surface, Path(path))


def _save_png(pygame: Any, surface: Any, target: Path) -> Path:
    """Save a surface as an owner-only PNG, atomically (a frame is participant data too)."""
    try:
        with atomic_writer(target) as stream:
            pygame.image.save(surface, stream, target.name)
    except (pygame.error, OSError) as exc:
        raise RenderError(f'cannot save frame to {target}: {exc}') from None
    return target
