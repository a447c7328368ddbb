"""How a subcommand runs: bad input to exit code 2 with one line, and its data root.

Every ``run(args)`` of :mod:`hvroc_ros.commands` is decorated with :func:`command`, so the mapping
holds whether it is called by ``hvroc``, by ``python -m hvroc_ros.commands.<name>`` or directly.
"""

import argparse
import functools
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from hvroc_ros.commands._args import missing_folders
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import private_dir

BAD_INPUT = 2

Run = Callable[[argparse.Namespace], int]


def command(run: Run) -> Run:
    """Wrap ``run`` so that a package error or a refused file ends as ``hvroc <name>: error: ...``.

    One line on stderr and exit code 2 (the project's rule for bad input), instead of a traceback;
    ``<name>`` is the module's, which is also the subcommand's.
    """
    name = run.__module__.rsplit('.', 1)[-1]

    @functools.wraps(run)
    def guarded(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except (HvrocError, OSError) as error:
            message = ' '.join(str(error).split('\n'))
            print(f'hvroc {name}: error: {message}', file=sys.stderr)
            return BAD_INPUT

    return guarded


@contextmanager
def output_root(path: Path) -> Iterator[Path]:
    """Create data root ``path`` and its missing parents (0o700) for the block.

    If the block raises, the folders created here are removed again while they are empty, so
    that input refused by the work itself (a spec check, a file's content) leaves nothing behind.
    """
    created = missing_folders(path)
    private_dir(path)
    try:
        yield path
    except BaseException:
        for folder in created:
            try:
                folder.rmdir()
            except OSError:  # something was written into it: keep it and its parents
                break
        raise
