"""Draw a :class:`~hvroc_ros.display.scene.Scene` with pygame-ce (headless, windowed, fullscreen).

pygame is imported lazily (:func:`_pygame`), so importing this module costs nothing and prints no
banner. Headless mode sets ``SDL_VIDEODRIVER=dummy`` before the display is initialised: drawing
and PNG dumps work without any screen, which is what the tests and CI use.

Coordinates are rounded half-to-even (Python's ``round``) to whole pixels; the scene keeps
floats so that its geometry is exact.
"""

import os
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
)
from hvroc_ros.io.files import atomic_writer

MODES = ('headless', 'windowed', 'fullscreen')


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
    surface.fill(scene.background)
    for primitive in scene.primitives:
        _draw_one(pygame, surface, primitive)


def _draw_one(pygame: Any, surface: Any, primitive: Primitive) -> None:
    if isinstance(primitive, RectShape):
        rect = pygame.Rect(
            round(primitive.x), round(primitive.y), round(primitive.width), round(primitive.height)
        )
        pygame.draw.rect(surface, primitive.colour, rect)
    elif isinstance(primitive, CircleShape):
        centre = (round(primitive.cx), round(primitive.cy))
        pygame.draw.circle(surface, primitive.colour, centre, round(primitive.radius))
    elif isinstance(primitive, LineShape):
        start = (round(primitive.x0), round(primitive.y0))
        end = (round(primitive.x1), round(primitive.y1))
        pygame.draw.line(surface, primitive.colour, start, end, primitive.width)
    else:
        raise RenderError(f'cannot draw {type(primitive).__name__}')


class Renderer:
    """A pygame-ce display for the falling-block scene.

    Parameters
    ----------
    config : SceneConfig
        Gives the surface size.
    mode : {'headless', 'windowed', 'fullscreen'}
        ``headless`` uses SDL's dummy video driver (no screen; PNG dumps only).
    vsync : bool
        Ask for a flip that waits for the vertical blank (windowed/fullscreen only; uses
        ``SCALED``). Ignored in headless mode.
    caption : str
        Window title.

    Raises
    ------
    RenderError
        If the mode is unknown or SDL cannot open the display.
    """

    def __init__(
        self,
        config: SceneConfig,
        *,
        mode: str = 'headless',
        vsync: bool = False,
        caption: str = 'hvroc',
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
            flags |= pygame.FULLSCREEN
        try:
            pygame.display.init()
            self.surface = pygame.display.set_mode(
                (config.width_px, config.height_px),
                flags,
                vsync=int(bool(vsync and mode != 'headless')),
            )
        except pygame.error as exc:
            raise RenderError(f'cannot open a {mode} display: {exc}') from None
        pygame.display.set_caption(caption)
        if mode != 'headless':
            pygame.mouse.set_visible(False)

    def draw(self, scene: Scene) -> None:
        """Draw ``scene`` onto the back buffer."""
        draw_primitives(self.surface, scene)

    def flip(self) -> None:
        """Show the back buffer (blocks until the vertical blank when vsync is on)."""
        self._pygame.display.flip()

    def quit_requested(self) -> bool:
        """Process window events; true if the window was closed or Escape pressed."""
        pygame = self._pygame
        requested = False
        for event in pygame.event.get():
            if event.type == pygame.QUIT or (
                event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE
            ):
                requested = True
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
