"""Argument set-up shared by the subcommands: the parser, the option types, the common options.

The types check at parse time, so that bad input (a missing file, an output path that cannot be
written) ends with one line and exit code 2 before anything is computed or written.
"""

import argparse
import math
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.graph import PILOT_INPUTS
from hvroc_ros.io.hvroc_config import MAX_SEED
from hvroc_ros.io.session_layout import LayoutError, validate_pseudonym
from hvroc_ros.io.subject_file import MAX_HORIZON, check_horizon
from hvroc_ros.run.params_file import ParamsFileError, load_params_file
from hvroc_ros.run.spec import TRANSPORTS

T = TypeVar('T')

NEW_FOLDERS = 'created if missing, with its missing parents, owner-only (0700)'
# Most reaches of one block: the task_scheduler's trials parameter allows no more, and a session
# refused there would already have created its run and bag.
MAX_TRIALS = 100_000
TRIALS_RANGE = f'1 .. {MAX_TRIALS}'
HORIZON_RANGE = f'2 .. {MAX_HORIZON}'
SEED_RANGE = f'0 .. {MAX_SEED}'

# A word that argparse would take for an option but is a value: '-0.12:0.12', '-.5'. None of our
# options starts with '-' and a digit, so after an option that takes a value it is that value.
_DASH_VALUE = re.compile(r'-\.?\d')


class OutputPathError(HvrocError, argparse.ArgumentTypeError):
    """An output path cannot be written; argparse reports it as a bad option value."""


class Parser(argparse.ArgumentParser):
    """``ArgumentParser`` with one-line errors and values that start with '-'.

    The project's rule for bad input is one line on stderr, so :meth:`error` drops the usage
    text. argparse reads ``--transition -0.12:0.12`` as two options; such a value right after an
    option that takes one is joined to it (``--transition=-0.12:0.12``) before parsing, so the
    form the docs show works.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.valued_options: set[str] = set()  # before super(), which adds --help
        super().__init__(*args, **kwargs)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        """Add an argument as argparse does; remember option strings that take one value."""
        action = super().add_argument(*args, **kwargs)
        if action.option_strings and action.nargs in (None, '?'):
            self.valued_options.update(action.option_strings)
        return action

    def parse_known_args(
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """Parse as argparse does, after joining dash-leading values to their options."""
        words: list[str] = []
        for word in sys.argv[1:] if args is None else args:
            if words and words[-1] in self.valued_options and _DASH_VALUE.match(word):
                words[-1] = f'{words[-1]}={word}'
            else:
                words.append(word)
        return super().parse_known_args(words, namespace)

    def error(self, message: str) -> NoReturn:
        """Exit with code 2 and the one line ``<prog>: error: <message>``."""
        self.exit(2, f'{self.prog}: error: {message}\n')


def _number(value: str, convert: Callable[[str], T], expected: str) -> T:
    try:
        return convert(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected {expected}, got {value!r}') from None


def existing_file(value: str) -> Path:
    """Argparse type: a path that must be an existing file."""
    path = Path(value)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f'no such file: {value}')
    return path


def params_file(value: str) -> Path:
    """Argparse type: a ROS 2 parameter file whose every value the nodes' tables accept."""
    try:
        load_params_file(value)
    except ParamsFileError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return Path(value)


def positive_int(value: str) -> int:
    """Argparse type: an integer >= 1."""
    number = _number(value, int, 'an integer')
    if number < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {number}')
    return number


def trials(value: str) -> int:
    """Argparse type: reaches of a block, 1 .. MAX_TRIALS (checked before a run is created)."""
    number = positive_int(value)
    if number > MAX_TRIALS:
        raise argparse.ArgumentTypeError(f'must be in {TRIALS_RANGE}, got {number}')
    return number


def int_range(low: int, high: int, why: str = '') -> Callable[[str], int]:
    """Return an argparse type: an integer in ``low .. high`` (``why``: the reason for a bound)."""
    reason = f' ({why})' if why else ''

    def bounded(value: str) -> int:
        number = _number(value, int, 'an integer')
        if not low <= number <= high:
            raise argparse.ArgumentTypeError(f'must be in {low} .. {high}{reason}, got {number}')
        return number

    return bounded


def horizon(value: str) -> int:
    """Argparse type: state samples 2 .. MAX_HORIZON (a typo must not allocate gigabytes)."""
    number = _number(value, int, 'an integer')
    if (problem := check_horizon(number)) is not None:
        raise argparse.ArgumentTypeError(problem)
    return number


def finite_float(value: str) -> float:
    """Argparse type: a finite number (``nan`` and ``inf`` parse as floats but mean nothing)."""
    number = _number(value, float, 'a number')
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f'must be a finite number, got {value!r}')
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
    if not (math.isfinite(start) and math.isfinite(target)):
        raise argparse.ArgumentTypeError(f'start and target must be finite: {value!r}')
    if start == target:
        raise argparse.ArgumentTypeError(f'start and target are the same: {value!r}')
    return start, target


def positive_float(value: str) -> float:
    """Argparse type: a number > 0."""
    number = _number(value, float, 'a number')
    if not number > 0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {number}')
    return number


def seed(value: str) -> int:
    """Argparse type: a seed in 0 .. MAX_SEED, the range the nodes' seed parameter takes."""
    number = _number(value, int, 'an integer')
    if not 0 <= number <= MAX_SEED:
        raise argparse.ArgumentTypeError(f'must be in {SEED_RANGE}, got {number}')
    return number


def pseudonym(value: str) -> str:
    """Argparse type: a participant pseudonym (checked before any folder is named after it)."""
    try:
        return validate_pseudonym(value)
    except LayoutError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def missing_folders(path: Path) -> list[Path]:
    """Return ``path`` and its parents that do not exist, deepest first."""
    missing = []
    for folder in (path, *path.parents):
        if folder.exists():
            break
        missing.append(folder)
    return missing


def _check_writable_folder(path: Path, folder: Path) -> None:
    if not folder.is_dir():
        raise OutputPathError(f'cannot write {path}: {folder} is a file, not a folder')
    # A probe, not os.access: access() says yes to root even where nothing can be created (/proc).
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        raise OutputPathError(f'cannot write {path}: cannot create files in {folder}') from None


def output_file(value: str | Path) -> Path:
    """Argparse type: a file to write; its folder must exist and be writable, it not a folder.

    Raises :class:`OutputPathError`, which is also an ``HvrocError`` for checks of derived paths.
    """
    path = Path(value)
    if path.is_dir():
        raise OutputPathError(f'cannot write {path}: it is a folder')
    if not path.parent.exists():
        raise OutputPathError(f'cannot write {path}: no such folder {path.parent}')
    _check_writable_folder(path, path.parent)
    return path


def output_file_or_stdout(value: str) -> str | Path:
    """Argparse type: ``-`` (standard output) or an :func:`output_file`."""
    return value if value == '-' else output_file(value)


def output_dir(value: str) -> Path:
    """Argparse type: a folder to write into, existing or to be created with its parents.

    Nothing is created here (only once the input is known good); the nearest existing folder on
    the way must be a writable folder.
    """
    path = Path(value)
    missing = missing_folders(path)
    if not missing and not path.is_dir():
        raise OutputPathError(f'cannot write into {path}: it is a file, not a folder')
    _check_writable_folder(path, missing[-1].parent if missing else path)
    return path


# The options several subcommands share: name -> (flags, argparse settings).
COMMON: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    'participant': (('--participant',), {
        'required': True, 'type': pseudonym, 'metavar': 'ID',
        'help': 'pseudonym of the participant (study code, e.g. P07)',
    }),
    'seed': (('--seed',), {
        'type': seed, 'default': 0, 'metavar': 'S', 'help': f'seed, {SEED_RANGE} (default 0)',
    }),
    'transport': (('--transport',), {
        'choices': TRANSPORTS, 'default': 'dds',
        'help': 'dds: one process per node over DDS (default); inprocess: the same nodes in one '
        'process without DDS, same bag (lockstep only, no display)',
    }),
    'pilot_input': (('--input',), {
        'dest': 'pilot_input', 'choices': PILOT_INPUTS, 'default': None,
        'help': 'pilot: a person drives the mass with this device through the display window '
        '(realtime, no robot, no --sim-human; --display windowed unless given; the mapping '
        'constants are config/session.yaml\'s /**/display block); marked PILOT everywhere',
    }),
    'quiet': (('--quiet',), {
        'action': 'store_true',
        'help': 'no live console and no progress lines; only the summary line(s)',
    }),
    'subject': (('--subject',), {
        'type': existing_file, 'default': None, 'metavar': 'FILE',
        'help': "subject YAML (default: the paper's subject)",
    }),
    'gains': (('--gains',), {
        'type': existing_file, 'default': None, 'metavar': 'FILE',
        'help': 'automation gains file (.npz) from `hvroc synthesize`',
    }),
    'trials': (('--trials',), {'type': trials, 'default': None, 'metavar': 'N'}),
    'horizon': (('--horizon',), {'type': horizon, 'default': None, 'metavar': 'N'}),
    'bags': (('bags',), {'nargs': '+', 'type': Path, 'metavar': 'BAG', 'help': 'bag directories'}),
    'transition': (('--transition',), {
        'type': transition, 'default': None, 'metavar': 'START:TARGET',
    }),
    'out_file': (('--out',), {'required': True, 'type': output_file, 'metavar': 'FILE'}),
    'out_dir': (('--out',), {'required': True, 'type': output_dir, 'metavar': 'DIR'}),
    'plot': (('--plot',), {'type': output_file, 'default': None, 'metavar': 'PNG'}),
    'params_file': (('--params-file',), {
        'type': params_file, 'default': None, 'metavar': 'FILE',
        'help': 'ROS 2 parameter file (the format of config/session.yaml: /**/NODE, NODE or /** '
        'blocks of ros__parameters) laid over the shipped defaults and, with --robot-driver, '
        'the person profile config/person_safety.yaml; checked against the nodes\' parameter '
        'ranges before anything starts; recorded in session.json',
    }),
}


def add_option(
    parser: argparse.ArgumentParser, name: str, *flags: str, **changes: Any
) -> argparse.Action:
    """Add the common option ``name`` of :data:`COMMON` to ``parser``.

    ``flags`` replace its option strings (the same kind of value under another name), ``changes``
    its settings (a command's own help, default or ``dest``).
    """
    default_flags, settings = COMMON[name]
    return parser.add_argument(*(flags or default_flags), **{**settings, **changes})


def add_driver_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--robot-driver PROFILE``, ``--emulate-driver`` and ``--driver-profiles FILE``.

    The profile is checked with the rest of the run spec (unknown, malformed, a frame the model
    lacks), before anything is written.
    """
    parser.add_argument(
        '--robot-driver', metavar='PROFILE', default=None,
        help='a robot driver profile of config/drivers.yaml (kuka_drivers, lbr_wrench, '
        'lbr_state): start the admittance bridge, not the simulated iiwa, against its topics',
    )
    parser.add_argument(
        '--emulate-driver', action='store_true',
        help='with --robot-driver: the driver emulator stands in for the driver (own cycle, '
        'smoothing, velocity-limit cut, noisy filtered estimate, delay); it keeps its own '
        'clock, so its sessions run in real time (hvroc session: with --sim-human --realtime)',
    )
    parser.add_argument(
        '--driver-profiles', type=existing_file, default=None, metavar='FILE',
        help='drivers file instead of the shipped config/drivers.yaml',
    )


def add_subcommand(
    subparsers: argparse._SubParsersAction,
    run: Callable[[argparse.Namespace], int],
    help: str | None = None,
    description: str | None = None,
) -> argparse.ArgumentParser:
    """Add the subparser of ``run``, named after its module (``commands/<name>.py``).

    ``help`` and ``description`` default to the module docstring's first line (the part after the
    colon) and its first paragraph, so that a command's summary is written once.
    """
    name = run.__module__.rsplit('.', 1)[-1]
    summary, _, body = (sys.modules[run.__module__].__doc__ or '').partition('\n\n')
    help = help or summary.partition(': ')[2].strip().rstrip('.')
    description = description or ' '.join(body.split('\n\n')[0].split()) or help
    parser = subparsers.add_parser(name, help=help, description=description)
    parser.set_defaults(run=run)
    return parser


def from_args(cls: type[T], args: argparse.Namespace, **values: Any) -> T:
    """Build dataclass ``cls`` from the parsed arguments named like its fields, then ``values``.

    The options' ``dest`` names are the fields' names, so no command copies them one by one.
    """
    known = {f.name: getattr(args, f.name) for f in fields(cls) if hasattr(args, f.name)}
    return cls(**{**known, **values})
