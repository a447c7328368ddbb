"""Argument types shared by the subcommands (they validate at parse time)."""

import argparse
from pathlib import Path


def existing_file(value: str) -> Path:
    """Argparse type: a path that must be an existing file."""
    path = Path(value)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f'no such file: {value}')
    return path


def positive_int(value: str) -> int:
    """Argparse type: an integer >= 1."""
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {value!r}') from None
    if number < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {number}')
    return number


def horizon(value: str) -> int:
    """Argparse type: a horizon of at least 2 state samples."""
    number = positive_int(value)
    if number < 2:
        raise argparse.ArgumentTypeError(f'a horizon needs at least 2 samples, got {number}')
    return number


def transition(value: str) -> tuple[float, float]:
    """Argparse type: ``START:TARGET`` in metres, e.g. ``-0.12:0.12``."""
    parts = value.split(':')
    try:
        start, target = (float(part) for part in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'expected START:TARGET in metres, e.g. -0.12:0.12, got {value!r}'
        ) from None
    if start == target:
        raise argparse.ArgumentTypeError(f'start and target are the same: {value!r}')
    return start, target


def positive_float(value: str) -> float:
    """Argparse type: a number > 0."""
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {value!r}') from None
    if not number > 0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {number}')
    return number


def seed(value: str) -> int:
    """Argparse type: a seed in 0 .. 2**31 - 1."""
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {value!r}') from None
    if not 0 <= number < 2**31:
        raise argparse.ArgumentTypeError(f'must be in 0 .. 2**31 - 1, got {number}')
    return number
