"""Falling-block scene model: world state in, drawable primitives in pixels out (pure).

No pygame and no rclpy here, so the geometry is testable on its own and fully deterministic: the
same config, cursor, blocks and time always give the same primitives.

Geometry (pixels, origin top left, y down)::

    y = top_margin_px            top edge of a block that is fall_time_s from due
    |        [block]             bottom edge at  axis_y - (due - now) * fall_px_per_s
    |          |
    y = axis_y  ----+-----o-----+----   task axis; "+" target markers, "o" the cursor
                  -0.12   0   +0.12 m   x = width_px / 2 + x_m * px_per_m

with ``axis_y = height_px - axis_from_bottom_px``, ``px_per_m = width_px / span_m`` and
``fall_px_per_s = (axis_y - top_margin_px - block_height_px) / fall_time_s``. A block's bottom edge
reaches the axis exactly at its due time, rests there for ``linger_s`` (drawn in the "landed"
colour) and is then dropped. Blocks due more than ``fall_time_s`` ahead are not yet visible.

This module also holds the frame-pacing logic (:class:`FramePacer`), which is pure timing: every
time is passed in, nothing here reads a clock.
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from hvroc_ros import contract
from hvroc_ros.core.exceptions import HvrocError

Colour = tuple[int, int, int]


class SceneError(HvrocError, ValueError):
    """A scene configuration is invalid or the frame pacer was not started."""


@dataclass(frozen=True)
class Palette:
    """RGB colours of the scene (0-255 each)."""

    background: Colour = (16, 16, 24)
    axis: Colour = (200, 200, 200)
    target: Colour = (80, 160, 255)
    block: Colour = (255, 170, 0)
    landed: Colour = (150, 100, 30)
    cursor: Colour = (255, 40, 40)
    pilot: Colour = (255, 0, 200)


def _check_positive(value: float, name: str, *, integer: bool = False) -> None:
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind):
        raise SceneError(f'{name} must be {"an int" if integer else "a number"}, got {value!r}')
    if not math.isfinite(value) or value <= 0:
        raise SceneError(f'{name} must be finite and > 0, got {value!r}')


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """Screen mapping and look of the falling-block display.

    The fields up to ``block_width_m`` are the display node's parameters and have no default
    here: their defaults live once, in ``config/session.yaml``.

    Attributes
    ----------
    width_px, height_px : int
        Surface size [px].
    span_m : float
        World width shown across ``width_px``, centred on x = 0 [m].
    fall_time_s : float
        How long a block is visible before it is due [s].
    linger_s : float
        How long a landed block stays after its due time [s] (0 removes it at due).
    block_width_m : float
        Block width in world units [m], so it scales with the mapping.
    axis_from_bottom_px : int
        Distance of the task axis from the bottom edge [px].
    top_margin_px : int
        Top edge of a block that has just appeared [px].
    block_height_px : int
        Block height [px].
    cursor_radius_px : int
        Radius of the cursor disc [px].
    target_half_height_px : int
        Half-height of the vertical target markers [px].
    line_width_px : int
        Width of the axis and target lines [px].
    targets_m : tuple of float
        Target positions (world) [m]; all must lie inside the span.
    palette : Palette
        Colours.

    Raises
    ------
    SceneError
        On construction, if any value is non-finite, non-positive, of the wrong type, a target
        lies outside the span, or the axis leaves no room to fall.
    """

    width_px: int
    height_px: int
    span_m: float
    fall_time_s: float
    linger_s: float
    block_width_m: float
    axis_from_bottom_px: int = 120
    top_margin_px: int = 20
    block_height_px: int = 24
    cursor_radius_px: int = 12
    target_half_height_px: int = 18
    line_width_px: int = 3
    targets_m: tuple[float, ...] = contract.TARGETS_M
    palette: Palette = field(default_factory=Palette)

    def __post_init__(self) -> None:
        """Validate every field (see the class docstring)."""
        for name in (
            'width_px',
            'height_px',
            'axis_from_bottom_px',
            'block_height_px',
            'cursor_radius_px',
            'target_half_height_px',
            'line_width_px',
        ):
            _check_positive(getattr(self, name), name, integer=True)
        if (
            isinstance(self.top_margin_px, bool)
            or not isinstance(self.top_margin_px, int)
            or (self.top_margin_px < 0)
        ):
            raise SceneError(f'top_margin_px must be an int >= 0, got {self.top_margin_px!r}')
        for name in ('span_m', 'fall_time_s', 'block_width_m'):
            _check_positive(getattr(self, name), name)
        if (
            isinstance(self.linger_s, bool)
            or not isinstance(self.linger_s, (int, float))
            or (not math.isfinite(self.linger_s) or self.linger_s < 0)
        ):
            raise SceneError(f'linger_s must be finite and >= 0, got {self.linger_s!r}')
        if self.fall_height_px <= 0:
            raise SceneError(
                f'no room to fall: axis at y = {self.axis_y_px} px leaves '
                f'{self.fall_height_px} px below the top margin ({self.top_margin_px} px) and '
                f'the block height ({self.block_height_px} px)'
            )
        half_span = self.span_m / 2
        for target in self.targets_m:
            if not math.isfinite(target) or abs(target) > half_span:
                raise SceneError(
                    f'target {target!r} m lies outside the span shown (+-{half_span} m)'
                )

    @property
    def px_per_m(self) -> float:
        """Horizontal scale [px/m]."""
        return self.width_px / self.span_m

    @property
    def axis_y_px(self) -> int:
        """Vertical position of the task axis [px from the top]."""
        return self.height_px - self.axis_from_bottom_px

    @property
    def fall_height_px(self) -> int:
        """Distance a block's bottom edge travels in ``fall_time_s`` [px]."""
        return self.axis_y_px - self.top_margin_px - self.block_height_px

    @property
    def fall_px_per_s(self) -> float:
        """Falling speed of a block [px/s]."""
        return self.fall_height_px / self.fall_time_s


@dataclass(frozen=True)
class Block:
    """One announced block: where and when it lands.

    Attributes
    ----------
    trial : int
        Trial identifier from the task scheduler.
    target_m : float
        Target position (world) [m].
    due_s : float
        Time at which the block reaches the axis [s] (ROS time).
    """

    trial: int
    target_m: float
    due_s: float


@dataclass(frozen=True)
class RectShape:
    """Filled axis-aligned rectangle; ``(x, y)`` is the top-left corner [px]."""

    role: str
    x: float
    y: float
    width: float
    height: float
    colour: Colour
    trial: int | None = None

    @property
    def bottom(self) -> float:
        """Bottom edge [px]."""
        return self.y + self.height

    @property
    def centre_x(self) -> float:
        """Horizontal centre [px]."""
        return self.x + self.width / 2


@dataclass(frozen=True)
class CircleShape:
    """Filled disc centred on ``(cx, cy)`` [px]."""

    role: str
    cx: float
    cy: float
    radius: float
    colour: Colour


@dataclass(frozen=True)
class LineShape:
    """Straight line from ``(x0, y0)`` to ``(x1, y1)`` [px] of ``width`` px."""

    role: str
    x0: float
    y0: float
    x1: float
    y1: float
    width: int
    colour: Colour


@dataclass(frozen=True)
class TextShape:
    """One line of text whose top-left corner is ``(x, y)`` [px], ``size_px`` high."""

    role: str
    x: float
    y: float
    text: str
    size_px: int
    colour: Colour


Primitive = RectShape | CircleShape | LineShape | TextShape

PILOT_MARK = 'PILOT'  # shown on every frame of a pilot session: never mistaken for real data


@dataclass(frozen=True)
class Scene:
    """What one frame shows: primitives in drawing order (later ones on top)."""

    now_s: float
    background: Colour
    primitives: tuple[Primitive, ...]

    def by_role(self, role: str) -> tuple[Primitive, ...]:
        """Return the primitives of one role: axis, target, block, landed, cursor or pilot."""
        return tuple(p for p in self.primitives if p.role == role)


def pilot_mark(config: SceneConfig) -> TextShape:
    """Return the :data:`PILOT_MARK` text, top left, twice a block's height."""
    size = config.block_height_px
    return TextShape('pilot', size, size, PILOT_MARK, 2 * size, config.palette.pilot)


def world_to_px_x(config: SceneConfig, x_m: float) -> float:
    """Return the screen column of a world position: ``width_px / 2 + x_m * px_per_m``."""
    return config.width_px / 2 + x_m * config.px_per_m


def block_bottom_px(config: SceneConfig, due_s: float, now_s: float) -> float:
    """Return the y of a block's bottom edge [px]: ``axis_y - (due - now) * fall_px_per_s``.

    After the due time the block rests on the axis (``axis_y``).
    """
    time_left = max(due_s - now_s, 0.0)
    return config.axis_y_px - time_left * config.fall_px_per_s


def is_visible(config: SceneConfig, block: Block, now_s: float) -> bool:
    """Return whether ``due - fall_time <= now <= due + linger`` holds."""
    return block.due_s - config.fall_time_s <= now_s <= block.due_s + config.linger_s


def prune_blocks(config: SceneConfig, blocks: Sequence[Block], now_s: float) -> list[Block]:
    """Drop the blocks whose linger has passed (``now > due + linger``); keep the order."""
    return [b for b in blocks if now_s <= b.due_s + config.linger_s]


def block_shape(config: SceneConfig, block: Block, now_s: float) -> RectShape:
    """Return the rectangle of one block at ``now_s`` (whether visible or not)."""
    width = config.block_width_m * config.px_per_m
    bottom = block_bottom_px(config, block.due_s, now_s)
    landed = now_s >= block.due_s
    return RectShape(
        role='landed' if landed else 'block',
        x=world_to_px_x(config, block.target_m) - width / 2,
        y=bottom - config.block_height_px,
        width=width,
        height=config.block_height_px,
        colour=config.palette.landed if landed else config.palette.block,
        trial=block.trial,
    )


def build_scene(
    config: SceneConfig,
    *,
    cursor_m: float | None,
    blocks: Sequence[Block],
    now_s: float,
    pilot: bool = False,
) -> Scene:
    """Return the primitives of one frame.

    Parameters
    ----------
    config : SceneConfig
        Screen mapping.
    cursor_m : float or None
        Cursor world position p [m]; ``None`` (no state received yet) draws no cursor. A
        position outside the span is drawn at the nearest screen edge.
    blocks : sequence of Block
        Announced blocks; those not visible at ``now_s`` are skipped.
    now_s : float
        Current time [s], on the same clock as the blocks' due times.
    pilot : bool
        Mark the frame as a pilot session's (:data:`PILOT_MARK`, top left).

    Returns
    -------
    Scene
        Axis, target markers, blocks (earliest due drawn last, i.e. on top), the cursor, then
        the pilot mark.
    """
    palette = config.palette
    axis_y = config.axis_y_px
    primitives: list[Primitive] = [
        LineShape('axis', 0.0, axis_y, config.width_px, axis_y, config.line_width_px, palette.axis)
    ]
    half = config.target_half_height_px
    for target in config.targets_m:
        x = world_to_px_x(config, target)
        primitives.append(
            LineShape(
                'target', x, axis_y - half, x, axis_y + half, config.line_width_px, palette.target
            )
        )
    visible = [b for b in blocks if is_visible(config, b, now_s)]
    visible.sort(key=lambda b: (-b.due_s, b.trial))
    primitives.extend(block_shape(config, b, now_s) for b in visible)
    if cursor_m is not None and math.isfinite(cursor_m):
        x = min(max(world_to_px_x(config, cursor_m), 0.0), float(config.width_px))
        primitives.append(
            CircleShape('cursor', x, axis_y, config.cursor_radius_px, palette.cursor)
        )
    if pilot:
        primitives.append(pilot_mark(config))
    return Scene(now_s=now_s, background=palette.background, primitives=tuple(primitives))


@dataclass(frozen=True)
class Instructions:
    """A text screen of ``config/instructions.yaml``: a block's instructions or a break.

    ``start`` is the prompt under the lines (the key that starts a block); a break screen has
    none (``''``): the operator ends it by starting the next block.
    """

    title: str
    lines: tuple[str, ...]
    start: str


# The break screens between blocks (hvroc_ros.display.break_screen), by what happens meanwhile:
# the next block is prepared (after the human block: identification and synthesis), the
# participant answers the questionnaires of the block just done, or the study is over.
BREAK_STAGES = ('prepare', 'questionnaires', 'end')


def instructions_for(document: Mapping[str, Any], condition: str) -> Instructions:
    """Return the instructions of a condition from the parsed instructions file.

    ``human`` has its own text; ``high`` and ``low`` share ``assisted`` (a participant is not
    told which assistance runs).

    Raises
    ------
    SceneError
        If the file lacks the condition's title or lines, or the start prompt.
    """
    key = 'human' if condition == 'human' else 'assisted'
    entry = document.get(key)
    start = document.get('start')
    if not isinstance(entry, Mapping) or not isinstance(start, str):
        raise SceneError(f'instructions: expected a mapping {key!r} and a text start')
    title, lines = entry.get('title'), entry.get('lines')
    if not isinstance(title, str) or not _text_lines(lines):
        raise SceneError(f'instructions: {key} needs a text title and a list of text lines')
    return Instructions(title=title, lines=tuple(lines), start=start)


def break_for(document: Mapping[str, Any], stage: str) -> Instructions:
    """Return the break screen of a stage (:data:`BREAK_STAGES`) from the instructions file.

    The file's ``break`` mapping holds a ``title`` and, per stage, a list of lines.

    Raises
    ------
    SceneError
        If the stage is unknown, or the file lacks the title or the stage's lines.
    """
    if stage not in BREAK_STAGES:
        raise SceneError(f'break: expected a stage of {BREAK_STAGES}, got {stage!r}')
    entry = document.get('break')
    if not isinstance(entry, Mapping):
        raise SceneError('instructions: expected a mapping \'break\'')
    title, lines = entry.get('title'), entry.get(stage)
    if not isinstance(title, str) or not _text_lines(lines):
        raise SceneError(f'instructions: break needs a text title and a list of text lines '
                         f'{stage!r}')
    return Instructions(title=title, lines=tuple(lines), start='')


def _text_lines(lines: Any) -> bool:
    return isinstance(lines, list) and all(isinstance(line, str) for line in lines)


def instructions_scene(
    config: SceneConfig, instructions: Instructions, *, now_s: float, pilot: bool = False
) -> Scene:
    """Return a text screen: title, lines and the start prompt (if any), centred vertically."""
    palette = config.palette
    size = config.block_height_px
    left = config.width_px / 10
    rows = [(instructions.title, 2 * size), *((line, size) for line in instructions.lines)]
    if instructions.start:
        rows += [('', size), (instructions.start, size)]
    y = (config.height_px - sum(1.5 * height for _, height in rows)) / 2
    primitives: list[Primitive] = []
    for text, height in rows:
        if text:
            primitives.append(TextShape('instructions', left, y, text, height, palette.axis))
        y += 1.5 * height
    if pilot:
        primitives.append(pilot_mark(config))
    return Scene(now_s=now_s, background=palette.background, primitives=tuple(primitives))


def block_from_event(event: Mapping[str, Any]) -> Block | None:
    """Return the block an ``announce`` event adds, or ``None`` for any other phase.

    ``event`` comes from :func:`hvroc_ros.contract.decode_event`, which has checked its fields;
    the due time is the stamp of the trial's first step, ``due_ns``, on the ROS clock.
    """
    if event['phase'] != 'announce':
        return None
    return Block(
        trial=int(event['trial']),
        target_m=float(event['target']),
        due_s=event['due_ns'] / contract.NS_PER_S,
    )


@dataclass(frozen=True)
class FrameTiming:
    """Timing of one drawn frame.

    Attributes
    ----------
    frame : int
        Frame number, from 0.
    flip_s : float
        When the frame was flipped [s].
    interval_s : float
        Since the previous flip [s] (NaN for frame 0).
    data_age_s : float
        ``flip_s`` minus the receipt time of the newest state drawn [s] (NaN if none yet).
    stale : bool
        ``data_age_s`` exceeds one frame period.
    skipped : int
        Frame slots missed before this frame (0 when on time).
    """

    frame: int
    flip_s: float
    interval_s: float
    data_age_s: float
    stale: bool
    skipped: int


@dataclass
class FramePacer:
    """Frame deadlines at a fixed rate plus per-frame data-age bookkeeping (pure timing).

    Deadlines are ``start + k / rate_hz``. A frame that is late by more than a period skips the
    missed slots instead of bursting to catch up. Every time is passed in by the caller, on one
    monotonic clock.

    Parameters
    ----------
    rate_hz : float
        Target frame rate [Hz], e.g. 60.

    Examples
    --------
    >>> pacer = FramePacer(60.0)
    >>> pacer.start(10.0)
    >>> pacer.wait_time(10.0)
    0.0
    >>> timing = pacer.frame_done(flip_s=10.004, data_stamp_s=9.998)
    >>> round(timing.data_age_s, 6), timing.stale, round(pacer.wait_time(10.004), 6)
    (0.006, False, 0.012667)
    """

    rate_hz: float
    _deadline: float = field(default=math.nan, init=False, repr=False)
    _last_flip: float = field(default=math.nan, init=False, repr=False)
    _frames: int = field(default=0, init=False, repr=False)
    _skipped: int = field(default=0, init=False, repr=False)
    _stale: int = field(default=0, init=False, repr=False)
    _max_age: float = field(default=math.nan, init=False, repr=False)
    _first_flip: float = field(default=math.nan, init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate the rate."""
        _check_positive(self.rate_hz, 'rate_hz')

    @property
    def period_s(self) -> float:
        """Frame period [s]."""
        return 1.0 / self.rate_hz

    def start(self, now_s: float) -> None:
        """Make ``now_s`` the deadline of frame 0."""
        self._deadline = now_s

    @property
    def deadline_s(self) -> float:
        """Deadline of the next frame [s] (NaN before :meth:`start`)."""
        return self._deadline

    def wait_time(self, now_s: float) -> float:
        """Return how long to wait before drawing the next frame [s] (0 if due or late)."""
        if math.isnan(self._deadline):
            raise SceneError('FramePacer.start() must be called first')
        return max(self._deadline - now_s, 0.0)

    def frame_done(self, *, flip_s: float, data_stamp_s: float | None) -> FrameTiming:
        """Record a flip and move the deadline on; return the frame's timing.

        Parameters
        ----------
        flip_s : float
            When ``flip()`` returned [s].
        data_stamp_s : float or None
            When the newest state drawn in this frame was received [s]; ``None`` if none yet.
        """
        if math.isnan(self._deadline):
            raise SceneError('FramePacer.start() must be called first')
        period = self.period_s
        skipped = max(math.floor((flip_s - self._deadline) / period), 0)
        self._deadline += (skipped + 1) * period
        age = math.nan if data_stamp_s is None else flip_s - data_stamp_s
        stale = not math.isnan(age) and age > period
        timing = FrameTiming(
            frame=self._frames,
            flip_s=flip_s,
            interval_s=flip_s - self._last_flip,
            data_age_s=age,
            stale=stale,
            skipped=skipped,
        )
        if self._frames == 0:
            self._first_flip = flip_s
        self._frames += 1
        self._skipped += skipped
        self._stale += int(stale)
        if not math.isnan(age):
            self._max_age = age if math.isnan(self._max_age) else max(self._max_age, age)
        self._last_flip = flip_s
        return timing

    def summary(self) -> dict[str, float]:
        """Return the frame statistics so far.

        Returns
        -------
        dict
            ``frames``; ``rate_hz`` (measured mean); ``skipped`` slots; ``stale`` (frames whose
            data was older than one period); ``max_data_age_s`` (NaN before any state).
        """
        span = self._last_flip - self._first_flip
        rate = (self._frames - 1) / span if self._frames > 1 and span > 0 else math.nan
        return {
            'frames': self._frames,
            'rate_hz': rate,
            'skipped': self._skipped,
            'stale': self._stale,
            'max_data_age_s': self._max_age,
        }
